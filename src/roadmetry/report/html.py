# SPDX-License-Identifier: BSD-3-Clause
"""The survey report: one self-contained HTML file (opens offline: figures embedded as
PNG, no scripts or styles fetched from anywhere) and the same figures as PNG files.

Drawn from a :class:`~roadmetry.export.view.RunView`: the run just computed, or a
finished run's folder read back (:func:`roadmetry.export.view.open_run`):

* the map: the path and every 10 m lane section coloured by condition (MCI rating), the
  deformation regions outlined, in the survey's CRS (no basemap);
* rut depth and IRI along the station, per lane and wheel path (the drone study's IRI
  plot per lane);
* transverse profiles of the worst, a middling and the best section: every pass and
  their mean, relative to the lane's markings (the car-roof study's Fig. 7);
* the comparison with a reference survey where ``compare/`` holds one (Fig. 8 of the
  car-roof study);
* the deviation map with the deformation regions (the SfM study's Fig. 15);
* the sections ranked by level of distress, coloured green to red (its Table 5);
* the quality flags, and the parameters used (``config.yaml``).
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import shapely
from matplotlib.patches import Rectangle

from roadmetry.condition.classes import CONDITIONS, condition
from roadmetry.condition.classes import as_float as _f
from roadmetry.errors import OutputError
from roadmetry.export.files import atomic_file
from roadmetry.export.gpkg import section_polygon, write_geopackage, write_map_rasters
from roadmetry.export.view import RunView

#: The figures, in the report's order: file name and caption.
FIGURES = (
    ("map.png", "Sections (10 m, per lane) coloured by condition; deformation regions "
     "outlined in black"),
    ("along.png", "Rut depth per 10 m section and IRI per wheel path along the road, per "
     "lane"),
    ("transverse.png", "Transverse profiles relative to the lane's markings: every pass "
     "(thin) and their mean (thick)"),
    ("deviation.png", "Deviation from the reference surface (the depth map) with the "
     "deformation regions"),
)


def _rgb(name):
    for n, _, rgb in CONDITIONS:
        if n == name:
            return tuple(int(c) / 255 for c in rgb.split(","))
    return (0.6, 0.6, 0.6)


def _save(fig, path: Path) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    data = buf.getvalue()
    with atomic_file(path, overwrite=True) as tmp:
        tmp.write_bytes(data)
    return data


def figure_map(run: RunView, sections, path: Path) -> bytes:

    fig, ax = plt.subplots(figsize=(9, 7))
    f = run.frame
    x, y = run.world(f.station_m, np.zeros_like(f.station_m))
    ax.plot(x, y, color="0.3", lw=0.8, label="path")
    ten = [r for r in sections if _f(r["section_m"]) == 10.0] or sections
    for r in ten:
        poly = section_polygon(run, _f(r["s_start_m"]), _f(r["s_end_m"]), _f(r["t_right_m"]),
                               _f(r["t_left_m"]))
        for g in getattr(poly, "geoms", [poly]):
            if g.geom_type == "Polygon":
                px, py = g.exterior.xy
                ax.fill(px, py, color=_rgb(condition(r.get("mci"))), lw=0)
    for ft in run.feature_list("deformation_regions.geojson"):
        g = shapely.geometry.shape(ft["geometry"])
        for part in getattr(g, "geoms", [g]):
            px, py = part.exterior.xy
            ax.plot(px, py, color="k", lw=0.6)
    for name, label, _ in CONDITIONS:
        ax.fill([], [], color=_rgb(name), label=f"{name} ({label})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (CRS units)")
    ax.set_ylabel("y (CRS units)")
    ax.ticklabel_format(useOffset=False, style="plain")
    # a fixed place beside the map: "best" searches every vertex drawn (minutes on a long
    # road's regions)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    label = run.summary.get("crs")
    ax.set_title(f"{label if label not in (None, 'none') else 'local CRS'}: "
                 f"{f.length_m:.0f} m")
    return _save(fig, path)


def figure_along(sections, path: Path) -> bytes:
    ten = [r for r in sections if _f(r["section_m"]) == 10.0] or sections
    lanes = sorted({int(_f(r["lane"])) for r in ten})
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for lane in lanes:
        rows = [r for r in ten if int(_f(r["lane"])) == lane]
        mid = np.array([(_f(r["s_start_m"]) + _f(r["s_end_m"])) / 2 for r in rows])
        for key, style in (("rut_right_mm", "-"), ("rut_left_mm", "--")):
            axes[0].plot(mid, [_f(r[key]) for r in rows], style, lw=1,
                         label=f"lane {lane} {key.split('_')[1]}")
        for key, marker in (("iri_right_m_per_km", "o"), ("iri_left_m_per_km", "^")):
            axes[1].scatter(mid, [_f(r[key]) for r in rows], s=8, marker=marker,
                            label=f"lane {lane} {key.split('_')[1]}")
    axes[0].set_ylabel("rut depth, mm")
    axes[1].set_ylabel("IRI per 10 m, m/km")
    axes[1].set_xlabel("station, m")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=4, loc="upper right")
    return _save(fig, path)


def _profiles(run: RunView):
    """Per (section start, lane) of the 10 m sections: {'mean': (t, mm), pass: (t, mm)}."""
    out: dict = {}
    for name, key in (("section_profiles.csv", None), ("section_profiles_passes.csv", "pass")):
        rows = run.table(name)
        if rows is None:
            continue
        for r in rows:
            if _f(r["section_m"]) != 10.0:
                continue
            k = (_f(r["s_start_m"]), int(_f(r["lane"])))
            which = "mean" if key is None else int(_f(r[key]))
            out.setdefault(k, {}).setdefault(which, ([], []))
            out[k][which][0].append(_f(r["t_m"]))
            out[k][which][1].append(_f(r["height_mm"]))
    return out


def figure_transverse(run: RunView, sections, path: Path) -> bytes:
    ten = [r for r in sections if _f(r["section_m"]) == 10.0 and np.isfinite(_f(r["rut_max_mm"]))]
    prof = _profiles(run)
    ten.sort(key=lambda r: _f(r["rut_max_mm"]))
    picks = [ten[-1], ten[len(ten) // 2], ten[0]] if ten else []
    fig, axes = plt.subplots(1, max(1, len(picks)), figsize=(12, 3.6), squeeze=False)
    for ax, r, title in zip(axes[0], picks, ("deepest rut", "median", "shallowest")):
        k = (_f(r["s_start_m"]), int(_f(r["lane"])))
        for which, (tt, zz) in sorted(prof.get(k, {}).items(), key=lambda kv: str(kv[0])):
            if which == "mean":
                ax.plot(tt, zz, color="k", lw=2, label="mean (smoothed)")
            else:
                ax.plot(tt, zz, lw=0.8, alpha=0.8, label=f"pass {which}")
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_title(f"{title}: lane {k[1]}, {k[0]:.0f}-{k[0] + 10:.0f} m, "
                     f"{_f(r['rut_max_mm']):.1f} mm", fontsize=9)
        ax.set_xlabel("offset t, m")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel("height relative to the markings, mm")
    return _save(fig, path)


def figure_deviation(run: RunView, path: Path) -> bytes:

    fig, ax = plt.subplots(figsize=(12, 3.8))
    g = run.raster("deviation.tif")
    if g is not None:
        dev = 1000 * g.stats["deviation_m"]
        sp = g.spec
        im = ax.imshow(dev.T, origin="lower", aspect="auto", cmap="RdBu", vmin=-30, vmax=30,
                       extent=(sp.s0_m, sp.s0_m + sp.n_s * sp.cell_s_m, sp.t0_m,
                               sp.t0_m + sp.n_t * sp.cell_t_m), interpolation="nearest")
        fig.colorbar(im, ax=ax, label="deviation, mm (negative: below the reference)")
        rows = run.table("deformation_regions.csv") or []
        for r in rows:
            if "s_min_m" in r:
                s0, s1, t0, t1 = (_f(r[k]) for k in ("s_min_m", "s_max_m", "t_min_m",
                                                     "t_max_m"))
            else:  # a run from before the regions' extents were written: about the centre
                s0, s1 = _f(r["s_m"]) - _f(r["length_m"]) / 2, _f(r["s_m"]) + _f(r["length_m"]) / 2
                t0, t1 = _f(r["t_m"]) - _f(r["width_m"]) / 2, _f(r["t_m"]) + _f(r["width_m"]) / 2
            ax.add_patch(Rectangle((s0, t0), s1 - s0, t1 - t0, fill=False, lw=0.7,
                                   color="k"))
        if rows:
            ax.plot([], [], color="k", lw=0.7, label="deformation regions (bounding boxes)")
            ax.legend(fontsize=7, loc="upper right")
        lanes = run.table("lanes.csv")
        if lanes:
            table = np.array([[float(v) for v in r.values()] for r in lanes], ndmin=2)
            for e in table[:, 1:].T:
                ax.plot(table[:, 0], e, color="0.2", lw=0.4, ls=":")
            lo, hi = np.nanmin(table[:, 1:]), np.nanmax(table[:, 1:])
            ax.set_ylim(lo - 0.5, hi + 0.5)
    ax.set_xlabel("station s, m")
    ax.set_ylabel("offset t, m")
    return _save(fig, path)


def figure_cracks(run: RunView, path: Path) -> bytes | None:
    """The crack map (the mesh's cells by the share the mesh rule counts cracked) in the
    road frame, where the cracks were measured."""
    g = run.raster("cracking.tif")
    if g is None:
        return None
    fig, ax = plt.subplots(figsize=(12, 3.2))
    sp = g.spec
    im = ax.imshow(g.stats["cracked_share"].T * 100, origin="lower", aspect="auto",
                   cmap="Oranges", vmin=0, vmax=100, interpolation="nearest",
                   extent=(sp.s0_m, sp.s0_m + sp.n_s * sp.cell_s_m, sp.t0_m,
                           sp.t0_m + sp.n_t * sp.cell_t_m))
    fig.colorbar(im, ax=ax, label="cell counted cracked, %")
    for r in run.table("cracks.csv") or []:
        ax.plot([_f(r["s_start_m"]), _f(r["s_end_m"])], [_f(r["t_start_m"]), _f(r["t_end_m"])],
                color="k", lw=0.4)
    ax.set_xlabel("station s, m")
    ax.set_ylabel("offset t, m")
    return _save(fig, path)


def cracks_text(summary: dict) -> str:
    """What the report says of the cracks: how they were measured, or why they were not
    (and that the MCI then takes no cracking)."""
    c = summary.get("cracks")
    if not c:
        return "<p>Cracks were not measured in this run.</p>"
    if not c.get("measured"):
        return (f"<p>Cracks not measured: {html.escape(str(c.get('reason', '')))}. The MCI "
                "is computed with a cracking ratio of 0 (rut depth and flatness only).</p>")
    return (f"<p>Cracks measured from the points' {html.escape(str(c['source']))} at "
            f"{c['pixel_mm']} mm a pixel ({html.escape(str(c['method']))}; the narrowest "
            f"crack such points show is about {c['min_width_mm']} mm wide): "
            f"{c['cracks']} crack lines, {c['length_m']} m in all; each section's cracking "
            f"ratio by the {c['mesh_cell_m']} m mesh rule (crack_ratio_pct) is the C of its "
            "MCI.</p>")


def figure_compare(run: RunView, path: Path) -> bytes | None:
    """The scatter of a comparison with a reference survey, if ``compare/`` holds one."""
    rows = run.table("compare/heights.csv")
    if rows is None:
        return None
    ref = np.array([_f(r["reference_mm"]) for r in rows])
    ours = np.array([_f(r["ours_mm"]) for r in rows])
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(ref, ours, s=2, alpha=0.4)
    lim = np.nanmax(np.abs(np.concatenate([ref, ours]))) if rows else 1.0
    ax.plot([-lim, lim], [-lim, lim], color="k", lw=0.8, label="y = x")
    ax.set_xlabel("reference, mm")
    ax.set_ylabel("ours, mm")
    ax.legend(loc="upper left")
    return _save(fig, path)


def _colour(value, lo, hi):
    """Green (lo) to red (hi) as a CSS colour; grey for no value."""
    if not np.isfinite(value):
        return "#ddd"
    u = float(np.clip((value - lo) / (hi - lo), 0, 1)) if hi > lo else 0.0
    r = int(40 + 200 * u)
    g = int(170 - 120 * u)
    return f"rgb({r},{g},60)"


RANK_COLUMNS = (("lane", "lane", None), ("s_start_m", "from, m", None),
                ("s_end_m", "to, m", None), ("rut_max_mm", "rut, mm", (0, 25)),
                ("mri_m_per_km", "MRI, m/km", (1, 6)),
                ("deformation_area_pct", "deformed, %", (0, 30)),
                ("dh_mm", "dH, mm", (0, 20)), ("distress_level_pct", "distress, %", (0, 30)),
                ("crack_ratio_pct", "cracking, %", (0, 30)),
                ("mci", "MCI", (10, 3)), ("flags", "flags", None))


def ranking_table(sections, top: int = 20) -> str:
    ten = [r for r in sections if _f(r["section_m"]) == 10.0] or sections
    ten = sorted(ten, key=lambda r: -np.nan_to_num(_f(r["distress_level_pct"]), nan=-1))[:top]
    head = "".join(f"<th>{html.escape(label)}</th>" for _, label, _ in RANK_COLUMNS)
    body = []
    for r in ten:
        cells = []
        for key, _, scale in RANK_COLUMNS:
            v = r.get(key, "")
            if scale is None:
                cells.append(f"<td>{html.escape(str(v))}</td>")
            else:
                x = _f(v)
                lo, hi = scale
                col = _colour(-x if lo > hi else x, -lo if lo > hi else lo,
                              -hi if lo > hi else hi)
                cells.append(f'<td style="background:{col};color:#fff">'
                             f"{'' if not np.isfinite(x) else f'{x:.2f}'}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def iri_noise_table(sections, profiles: dict) -> str:
    """Per lane and 100 m section: each wheel path's IRI, its noise's IRI and the noise's
    share of the profile's IRI, and whether it was taken out."""
    rows = [r for r in sections if _f(r.get("section_m")) == 100]
    if not rows or "iri_profile_right_m_per_km" not in rows[0]:
        return "<p>No 100 m section has a longitudinal profile.</p>"
    head = ("<tr><th>lane</th><th>from, m</th><th>to, m</th>" + "".join(
        f"<th>{w}: IRI, m/km</th><th>{w}: noise IRI, m/km</th><th>{w}: noise share</th>"
        for w in ("right", "left")) + "</tr>")
    body = []
    for r in rows:
        cells = [r["lane"], f"{_f(r['s_start_m']):.0f}", f"{_f(r['s_end_m']):.0f}"]
        for w in ("right", "left"):
            iri, noise = _f(r[f"iri_{w}_m_per_km"]), _f(r[f"iri_noise_{w}_m_per_km"])
            raw = _f(r[f"iri_profile_{w}_m_per_km"])
            out = " (taken out)" if np.isfinite(raw) and abs(raw - iri) > 1e-3 else ""
            share = noise / raw if np.isfinite(noise) and raw > 0 else np.nan
            cells += [f"{iri:.2f}", f"{noise:.2f}", f"{100 * share:.0f} %{out}"
                      if np.isfinite(share) else ""]
        body.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells)
                    + "</tr>")
    passes = profiles.get("noise_measured") == "passes"
    mode = profiles.get("iri_noise_correction", "")
    source = ("from the passes' differences (each pass's profile against the combined one)"
              if passes else "beside the line (the third differences across of its cells)")
    if mode == "off":
        taken = "it is not taken out of the IRI (off)"
    elif mode == "on" or passes:
        taken = f"it is taken out of the IRI in quadrature everywhere ({mode})"
    else:
        share = 100 * float(profiles.get("iri_noise_share", 0.0))
        taken = (f"it is taken out of the IRI in quadrature where it is {share:.0f} % of "
                 f"the profile's or more ({mode})")
    where = f"{source}; {taken}"
    how = (f"<p>Profiles along each wheel path's line every {profiles.get('dx_m', '')} m "
           f"with a footprint {profiles.get('footprint_m', '')} m wide across. The noise's "
           f"IRI is measured {where}.</p>") if profiles else ""
    return how + f"<table>{head}{''.join(body)}</table>"


def flags_table(sections) -> str:
    counts: dict[str, int] = {}
    for r in sections:
        for fl in filter(None, (r.get("flags") or "").split(";")):
            counts[fl] = counts.get(fl, 0) + 1
    if not counts:
        return "<p>No section carries a quality flag.</p>"
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>"
                   for k, v in sorted(counts.items()))
    return (f"<table><tr><th>flag</th><th>sections</th></tr>{rows}</table>"
            f"<p>Of {len(sections)} sections (all lengths).</p>")


CSS = """body{font-family:sans-serif;margin:2em;max-width:1200px;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}
td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}
th{background:#eee}figure{margin:1em 0}img{max-width:100%}
pre{background:#f6f6f6;padding:1em;font-size:11px;overflow:auto}
figcaption{font-size:13px;color:#555}"""


#: Marks on the page how many figures rendered (``data-figures="n/m"`` on the body), for
#: a reader's check and the tests' headless browser; the page needs nothing else to run.
LOADED_SCRIPT = ("<script>window.addEventListener('load',function(){var im=document.images,"
                 "n=0;for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)"
                 "n++;}document.body.setAttribute('data-figures',n+'/'+im.length);});"
                 "</script>")


def write_report(run: RunView, out_html, figures_dir) -> list[str]:
    """Render the figures (PNG into ``figures_dir``) and the HTML page ``out_html``."""
    matplotlib.use("Agg")
    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    sections = run.table("sections.csv") or []
    images = {}
    images["map.png"] = figure_map(run, sections, figures_dir / "map.png")
    images["along.png"] = figure_along(sections, figures_dir / "along.png")
    images["transverse.png"] = figure_transverse(run, sections, figures_dir / "transverse.png")
    images["deviation.png"] = figure_deviation(run, figures_dir / "deviation.png")
    compare = figure_compare(run, figures_dir / "compare.png")
    crack_map = figure_cracks(run, figures_dir / "cracks.png")
    if crack_map is not None:
        images["cracks.png"] = crack_map

    def img(name, caption):
        data = base64.b64encode(images[name]).decode("ascii")
        return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,'
                f'{data}"><figcaption>{html.escape(caption)}</figcaption></figure>')

    s = run.summary
    cfg = run.config_text
    crs = s.get("crs") if s.get("crs") not in (None, "none") else "none (local)"
    facts = [("software", s.get("software", "")), ("cloud", s.get("cloud", "")),
             ("points", s.get("points", "")), ("CRS", crs),
             ("road length, m", s.get("frame_length_m", "")),
             ("passes", len(s.get("pass_ids", [])) or s.get("passes", 1)),
             ("lanes", f"{s.get('lanes', '')} ({s.get('lanes_source', '')})"),
             ("deformation regions", s.get("deformation_regions", ""))]
    facts_html = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>"
                         for k, v in facts)
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>roadmetry survey report</title>", f"<style>{CSS}</style></head><body>",
             "<h1>Pavement condition survey</h1>", f"<table>{facts_html}</table>",
             "<h2>Map</h2>", img("map.png", FIGURES[0][1]),
             "<h2>Along the road</h2>", img("along.png", FIGURES[1][1]),
             "<h2>Transverse profiles</h2>", img("transverse.png", FIGURES[2][1]),
             "<h2>Comparison with a reference survey</h2>"]
    if compare is not None:
        images["compare.png"] = compare
        parts.append(img("compare.png", "Heights: reference (x) against ours (y)"))
    else:
        parts.append("<p>No reference survey compared with this one.</p>")
    parts += ["<h2>Deviation and deformation regions</h2>",
              img("deviation.png", FIGURES[3][1]),
              "<h2>Cracking</h2>", cracks_text(s)]
    if crack_map is not None:
        parts.append(img("cracks.png", "Crack map: the mesh's cells by the share counted "
                         "cracked, and each crack found drawn from its start to its end"))
    parts += ["<h2>Sections ranked by level of distress</h2>", ranking_table(sections),
              "<h2>IRI and the noise in it</h2>",
              iri_noise_table(sections, s.get("profiles", {})),
              "<h2>Quality flags</h2>", flags_table(sections),
              "<h2>Parameters</h2>", f"<pre>{html.escape(cfg)}</pre>", LOADED_SCRIPT,
              "</body></html>"]
    out_html = Path(out_html)
    with atomic_file(out_html, overwrite=True) as tmp:
        tmp.write_text("\n".join(parts), encoding="utf-8")
    return [out_html.name] + [f"{figures_dir.name}/{n}" for n in images]


#: What a run's export writes (besides the figures).
EXPORTS = ("survey.gpkg", "height_map.tif", "deviation_map.tif", "density_map.tif",
           "cracking_map.tif", "report.html")


def export_run(run: RunView, folder, *, geopackage: bool = True, report: bool = True,
               map_cell_m: float = 0.25, overwrite: bool = False) -> list[str]:
    """The GeoPackage, the map rasters and the report of ``run`` into ``folder`` (the run's
    folder: ``roadmetry report OUTDIR`` passes ``open_run(OUTDIR)``); refuses to replace
    them without ``overwrite``."""
    folder = Path(folder)
    there = [n for n in EXPORTS + ("figures",) if (folder / n).exists()]
    if there and not overwrite:
        raise OutputError(f"{folder}: {', '.join(there)} already there; add --overwrite to "
                          "render them again")
    written = []
    if geopackage:
        write_geopackage(run, folder / "survey.gpkg")
        written.append("survey.gpkg")
        written += write_map_rasters(run, folder, cell_m=map_cell_m)
    if report:
        written += write_report(run, folder / "report.html", folder / "figures")
    return written
