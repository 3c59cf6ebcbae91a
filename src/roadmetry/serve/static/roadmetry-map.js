// SPDX-License-Identifier: BSD-3-Clause
// The network map of `roadmetry serve`: sections as vector tiles coloured by a measure,
// filters, and a panel with a section's values, profiles and history (the server's JSON
// endpoints, docs/serve.md).
import * as maplibregl from "/static/maplibre/maplibre-gl.mjs";

const $ = (id) => document.getElementById(id);
// the database's words go into the page as text, never as markup
const esc = (v) => String(v).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
const state = { info: null, measure: "rut_max_mm", section: null, asof: "", road: "", lane: "" };
window.roadmetry = { ready: false, state };

const NAMES = {
  rut_max_mm: "Rut depth", mri_m_per_km: "MRI (mean IRI)", iri_right_m_per_km: "IRI right",
  iri_left_m_per_km: "IRI left", mci: "MCI", distress_level_pct: "Distress level",
  deformation_area_pct: "Deformation area", crack_ratio_pct: "Cracking ratio",
  rut_max_mm_per_year: "Rut depth change per year",
  mri_m_per_km_per_year: "MRI change per year",
};

async function getJSON(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: ${r.status}`);
  return r.json();
}

function query(extra = {}) {
  const p = new URLSearchParams();
  if (state.section !== null) p.set("section_m", state.section);
  if (state.asof) p.set("as_of", state.asof);
  for (const [k, v] of Object.entries(extra)) p.set(k, v);
  return p.toString();
}

function colour(measure) {
  const c = state.info.classes[measure];
  const step = ["step", ["get", measure], c.colors[0]];
  c.breaks.forEach((b, i) => step.push(b, c.colors[i + 1]));
  return ["case", ["has", measure], step, c.no_value];
}

function filter(kind) {
  const f = ["all", ["==", ["geometry-type"], kind]];
  if (state.road) f.push(["==", ["get", "road"], state.road]);
  if (state.lane) f.push(["==", ["get", "lane"], Number(state.lane)]);
  return f;
}

function legend() {
  const c = state.info.classes[state.measure];
  const rows = c.labels.map((label, i) =>
    `<div><span class="swatch" style="background:${esc(c.colors[i])}"></span>${esc(label)}</div>`);
  rows.push(`<div><span class="swatch" style="background:${c.no_value}"></span>not measured</div>`);
  $("legend").innerHTML = `<strong>${NAMES[state.measure] || state.measure}</strong>` +
    rows.join("");
}

function option(select, value, text) {
  const o = document.createElement("option");
  o.value = value;
  o.textContent = text;
  select.appendChild(o);
}

function tilesURL() {
  return `${location.origin}/tiles/{z}/{x}/{y}.pbf?${query()}`;
}

function restyle(map) {
  map.setPaintProperty("sections-fill", "fill-color", colour(state.measure));
  map.setPaintProperty("sections-line", "line-color", colour(state.measure));
  map.setFilter("sections-fill", filter("Polygon"));
  map.setFilter("sections-outline", filter("Polygon"));
  map.setFilter("sections-line", filter("LineString"));
  legend();
}

function reload(map) {
  map.getSource("network").setTiles([tilesURL()]);
  const raster = $("raster").value;
  if (map.getSource("raster")) map.getSource("raster").setTiles(
    [`${location.origin}/rasters/${raster}/{z}/{x}/{y}.png?${query()}`]);
}

async function listRasters(map) {
  const sel = $("raster");
  const keep = sel.value;
  sel.length = 1;
  const data = await getJSON(`/api/rasters?${query()}`);
  for (const r of data.rasters) option(sel, r.name, r.about);
  sel.value = data.rasters.some((r) => r.name === keep) ? keep : "";
  setRaster(map);
  fillOpacity(map);
}

function setRaster(map) {
  if (map.getLayer("raster")) map.removeLayer("raster");
  if (map.getSource("raster")) map.removeSource("raster");
  const name = $("raster").value;
  if (!name) return;
  map.addSource("raster", {
    type: "raster", tileSize: 256, maxzoom: 24,
    tiles: [`${location.origin}/rasters/${name}/{z}/{x}/{y}.png?${query()}`],
  });
  map.addLayer({ id: "raster", type: "raster", source: "raster" }, "sections-fill");
}

function fillOpacity(map) {
  // the sections see-through over a raster
  map.setPaintProperty("sections-fill", "fill-opacity", $("raster").value ? 0.25 : 0.85);
}

// -- charts ---------------------------------------------------------------------------

function chart(el, series, { xlabel = "", ylabel = "", points = false, empty = "not in the run folder" } = {}) {
  const all = series.flatMap((s) => s.x.map((x, i) => [x, s.y[i]]))
    .filter(([x, y]) => x !== null && y !== null && Number.isFinite(x) && Number.isFinite(y));
  if (!all.length) {
    el.innerHTML = `<p class="empty">${empty}</p>`;
    return;
  }
  const W = 400, H = 170, L = 44, R = 8, T = 8, B = 30;
  let [x0, x1] = [Math.min(...all.map((p) => p[0])), Math.max(...all.map((p) => p[0]))];
  let [y0, y1] = [Math.min(...all.map((p) => p[1])), Math.max(...all.map((p) => p[1]))];
  if (x1 === x0) { x0 -= 1; x1 += 1; }
  if (y1 === y0) { y0 -= 1; y1 += 1; }
  const pad = 0.05 * (y1 - y0);
  y0 -= pad; y1 += pad;
  const sx = (x) => L + (x - x0) / (x1 - x0) * (W - L - R);
  const sy = (y) => T + (y1 - y) / (y1 - y0) * (H - T - B);
  const fmt = (v) => Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 10 ? v.toFixed(1) : v.toFixed(2);
  let svg = `<svg viewBox="0 0 ${W} ${H}" xmlns="http://www.w3.org/2000/svg">`;
  svg += `<rect x="${L}" y="${T}" width="${W - L - R}" height="${H - T - B}" fill="none" stroke="#ccc"/>`;
  for (const v of [y0 + pad, (y0 + y1) / 2, y1 - pad]) {
    svg += `<text x="${L - 3}" y="${sy(v) + 3}" font-size="9" text-anchor="end">${fmt(v)}</text>`;
  }
  for (const v of [x0, (x0 + x1) / 2, x1]) {
    svg += `<text x="${sx(v)}" y="${H - B + 11}" font-size="9" text-anchor="middle">${fmt(v)}</text>`;
  }
  svg += `<text x="${(L + W) / 2}" y="${H - 4}" font-size="10" text-anchor="middle">${xlabel}</text>`;
  svg += `<text x="10" y="${(T + H - B) / 2}" font-size="10" text-anchor="middle" transform="rotate(-90 10 ${(T + H - B) / 2})">${ylabel}</text>`;
  let ly = T + 10;
  for (const s of series) {
    let d = "", pen = false;
    s.x.forEach((x, i) => {
      const y = s.y[i];
      if (x === null || y === null || !Number.isFinite(y)) { pen = false; return; }
      d += `${pen ? "L" : "M"}${sx(x).toFixed(1)},${sy(y).toFixed(1)}`;
      pen = true;
    });
    svg += `<path d="${d}" fill="none" stroke="${s.color}" stroke-width="${s.width || 1.2}"` +
      `${s.dash ? ` stroke-dasharray="${s.dash}"` : ""} data-series="${esc(s.label)}"/>`;
    if (points || s.points) {
      s.x.forEach((x, i) => {
        if (s.y[i] !== null) svg += `<circle cx="${sx(x)}" cy="${sy(s.y[i])}" r="3" fill="${s.color}"/>`;
      });
    }
    if (s.label) {
      svg += `<text x="${W - R - 4}" y="${ly}" font-size="9" text-anchor="end" fill="${s.color}">${esc(s.label)}</text>`;
      ly += 11;
    }
  }
  el.innerHTML = svg + "</svg>";
}

const PASS_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"];

async function openPanel(props) {
  const key = new URLSearchParams({
    survey_id: props.survey_id, lane: props.lane, section_m: props.section_m,
    s_start_m: props.s_start_m,
  }).toString();
  const [sec, tr, hist, lon] = await Promise.all([
    getJSON(`/api/section?${key}`), getJSON(`/api/section/transverse?${key}`),
    getJSON(`/api/section/history?${key}`),
    getJSON(`/api/longitudinal?survey_id=${props.survey_id}&lane=${props.lane}`),
  ]);
  $("panel").hidden = false;
  $("panel").dataset.key = key;
  $("title").textContent = `${sec.road}, lane ${sec.lane}, ` +
    `${sec.measures.s_start_m.value.toFixed(0)}-${sec.measures.s_end_m.value.toFixed(0)} m`;
  $("subtitle").innerHTML = `survey ${esc(sec.survey_id)} of ${esc(sec.date)}: ` +
    `<strong>${esc(sec.condition)}</strong>` +
    (sec.flags.length ? ` <span class="flag">flags: ${esc(sec.flags.join(", "))}</span>` : "");
  const shown = ["rut_max_mm", "rut_right_mm", "rut_left_mm", "iri_right_m_per_km",
    "iri_left_m_per_km", "mri_m_per_km", "mci", "cross_slope_pct", "deformation_area_pct",
    "distress_level_pct", "dh_mm", "dv_m3", "flatness_sigma_mm", "crack_ratio_pct",
    "crack_length_m", "points_per_m2", "passes"];
  let rows = shown.filter((m) => m in sec.measures).map((m) => {
    const v = sec.measures[m].value;
    return `<tr><td>${m}</td><td class="v" data-measure="${m}">${v === null ? "-" : esc(v)}</td>` +
      `<td>${esc(sec.measures[m].unit)}</td></tr>`;
  });
  if (sec.trend) {
    for (const m of ["rut_max_mm_per_year", "mri_m_per_km_per_year"]) {
      const v = sec.trend[m];
      const text = v === null ? "-" : Math.abs(v) < 5e-4 ? "0.000" : v.toFixed(3);
      rows.push(`<tr><td>${m}</td><td class="v" data-measure="${m}">${text}</td>` +
        `<td>${m.startsWith("rut") ? "mm/year" : "m/km/year"}</td></tr>`);
    }
  }
  $("values").innerHTML = rows.join("");
  // transverse: each pass and the section's profile
  const series = Object.entries(tr.passes).map(([p, s], i) => ({
    x: s.t_m, y: s.height_mm, color: PASS_COLOURS[i % PASS_COLOURS.length], label: `pass ${p}`,
    width: 0.8,
  }));
  series.push({ x: tr.t_m, y: tr.height_mm, color: "#000", label: "section (mean)", width: 2 });
  chart($("transverse"), series, { xlabel: "offset t, m", ylabel: "height, mm" });
  chart($("longitudinal"), [
    { x: lon.s_m, y: lon.right_mm, color: "#d62728", label: "right wheel path" },
    { x: lon.s_m, y: lon.left_mm, color: "#1f77b4", label: "left wheel path" },
  ], { xlabel: "station s, m", ylabel: "height, mm" });
  const iri = lon.iri[String(props.section_m)] || [];
  const mid = iri.map((r) => (r.s_start_m + r.s_end_m) / 2);
  chart($("iri"), [
    { x: mid, y: iri.map((r) => r.iri_right_m_per_km), color: "#d62728", label: "IRI right" },
    { x: mid, y: iri.map((r) => r.iri_left_m_per_km), color: "#1f77b4", label: "IRI left" },
    { x: [props.s_start_m, props.s_start_m], y: [0, Math.max(0, ...iri.map((r) => r.mri_m_per_km || 0))],
      color: "#999", dash: "3,2", label: "this section" },
  ], { xlabel: "station s, m", ylabel: "IRI, m/km" });
  const hsel = $("history-measure");
  const measures = Object.keys(hist.surveys[0] ? hist.surveys[0].measures : {});
  hsel.length = 0;
  for (const m of measures) option(hsel, m, NAMES[m] || m);
  hsel.value = measures.includes(state.measure) ? state.measure : measures[0];
  const draw = () => {
    const m = hsel.value;
    const t = (d) => new Date(d).getTime() / (365.25 * 864e5) + 1970;
    const s = [{ x: hist.surveys.map((r) => t(r.date)), y: hist.surveys.map((r) => r.measures[m]),
      color: "#000", label: `${NAMES[m] || m} per survey`, points: true }];
    const tr = hist.trend[m];
    if (tr) s.push({ x: [t(tr.from.date), t(tr.to.date)], y: [tr.from.value, tr.to.value],
      color: "#d62728", dash: "4,3", label: `trend ${tr.per_year.toFixed(3)}/year` });
    chart($("history"), s, { xlabel: "year", ylabel: state.info.classes[m] ? state.info.classes[m].unit : "",
      empty: "no value on any survey" });
  };
  hsel.onchange = draw;
  draw();
  window.roadmetry.panel = { section: sec, transverse: tr, history: hist, longitudinal: lon };
}

// -- the map --------------------------------------------------------------------------

async function main() {
  const info = await getJSON("/api/info");
  state.info = info;
  state.section = info.section_lengths_m[0];
  $("network").textContent = `${info.database}: ${info.roads.length} roads, ` +
    `${info.surveys.length} surveys, ${info.sections} sections`;
  for (const m of Object.keys(info.classes)) option($("measure"), m, NAMES[m] || m);
  $("measure").value = state.measure;
  for (const s of info.section_lengths_m) option($("section"), s, `${s} m`);
  for (const d of info.dates) option($("asof"), d, d);
  for (const r of info.roads) option($("road"), r, r);
  for (const l of info.lanes) option($("lane"), l, `lane ${l}`);

  const style = { version: 8, sources: {}, layers: [
    { id: "background", type: "background", paint: { "background-color": "#f2f1ed" } }] };
  if (info.basemap) {
    style.sources.basemap = { type: "raster", tiles: [info.basemap], tileSize: 256 };
    style.layers.push({ id: "basemap", type: "raster", source: "basemap" });
  }
  style.sources.network = { type: "vector", tiles: [tilesURL()], minzoom: 0, maxzoom: 20 };
  const lineWidth = ["interpolate", ["linear"], ["zoom"], 8, 1.5, 15, 5];
  style.layers.push(
    { id: "sections-fill", type: "fill", source: "network", "source-layer": "sections",
      filter: filter("Polygon"), paint: { "fill-color": colour(state.measure), "fill-opacity": 0.85 } },
    { id: "sections-outline", type: "line", source: "network", "source-layer": "sections",
      filter: filter("Polygon"), paint: { "line-color": "#555", "line-width": 0.5 } },
    { id: "sections-line", type: "line", source: "network", "source-layer": "sections",
      filter: filter("LineString"), paint: { "line-color": colour(state.measure), "line-width": lineWidth } },
    { id: "regions-fill", type: "fill", source: "network", "source-layer": "regions",
      paint: { "fill-color": "#6a3d9a", "fill-opacity": 0.25 } },
    { id: "regions-line", type: "line", source: "network", "source-layer": "regions",
      paint: { "line-color": "#6a3d9a", "line-width": 1.2 } },
  );
  const map = new maplibregl.Map({
    container: "map", style, attributionControl: false,
    bounds: info.bounds ? [[info.bounds[0], info.bounds[1]], [info.bounds[2], info.bounds[3]]] : undefined,
    fitBoundsOptions: { padding: 30 }, maxZoom: 22,
  });
  map.addControl(new maplibregl.NavigationControl(), "top-right");
  map.addControl(new maplibregl.ScaleControl({ unit: "metric" }), "bottom-left");
  window.roadmetry.map = map;
  legend();
  map.on("load", () => listRasters(map));
  map.once("idle", () => { window.roadmetry.ready = true; document.body.dataset.ready = "1"; });
  map.on("click", "sections-fill", (e) => openPanel(e.features[0].properties));
  map.on("click", "sections-line", (e) => map.flyTo({ center: e.lngLat, zoom: info.outline_zoom + 0.5 }));
  for (const layer of ["sections-fill", "sections-line"]) {
    map.on("mouseenter", layer, () => { map.getCanvas().style.cursor = "pointer"; });
    map.on("mouseleave", layer, () => { map.getCanvas().style.cursor = ""; });
  }
  $("measure").onchange = () => { state.measure = $("measure").value; restyle(map); };
  $("road").onchange = () => { state.road = $("road").value; restyle(map); };
  $("lane").onchange = () => { state.lane = $("lane").value; restyle(map); };
  $("section").onchange = () => { state.section = Number($("section").value); reload(map); };
  $("asof").onchange = () => { state.asof = $("asof").value; reload(map); listRasters(map); };
  $("raster").onchange = () => { setRaster(map); fillOpacity(map); };
  $("regions").onchange = () => {
    const v = $("regions").checked ? "visible" : "none";
    map.setLayoutProperty("regions-fill", "visibility", v);
    map.setLayoutProperty("regions-line", "visibility", v);
  };
  $("close").onclick = () => { $("panel").hidden = true; };
}

main().catch((e) => { document.body.dataset.error = String(e); throw e; });
