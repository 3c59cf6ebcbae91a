# SPDX-License-Identifier: BSD-3-Clause
"""The web map's server: a Starlette application over a :class:`NetworkView`.

Routes (JSON unless said; docs/serve.md documents each with an example):

- ``/`` the map page; ``/static/...`` its script, style and MapLibre GL JS (shipped in the
  package, with its licence);
- ``/api/info`` roads, dates, lanes, section lengths, extent, measures, colour classes;
- ``/tiles/{z}/{x}/{y}.pbf?section_m=&as_of=`` vector tiles: layer ``sections`` (outlines
  from ``map.outline_zoom`` on, else lines of lanes with each measure's worst value) and
  layer ``regions`` (deformation regions);
- ``/api/section?survey_id=&lane=&section_m=&s_start_m=`` one section's measures with
  units and flags;
- ``/api/section/transverse?...`` its transverse profile, each pass's and their mean;
- ``/api/section/history?...`` its place on every survey of the road, with the trend;
- ``/api/longitudinal?survey_id=&lane=`` the lane's wheel-path profiles and the IRI of its
  sections along the road;
- ``/api/sections?bbox=w,s,e,n&as_of=&section_m=`` the sections in a box (their keys and
  measures);
- ``/api/rasters?as_of=`` the raster layers of the shown surveys,
  ``/rasters/{name}/{z}/{x}/{y}.png?as_of=`` their PNG tiles.

Bad tile, bbox or key arguments get 400 with a message; a section that is not there 404.
"""

from __future__ import annotations

import logging
import math
import socket
from pathlib import Path

import numpy as np
import shapely
from starlette.applications import Starlette
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from roadmetry.config import MapConfig
from roadmetry.errors import InputError
from roadmetry.serve import runs
from roadmetry.serve.legend import classes
from roadmetry.serve.network import NetworkView, unit_of
from roadmetry.serve.tiles import (
    check_bbox,
    check_tile,
    encode_layer,
    metres_per_pixel,
    polygon_parts,
    tile_bounds,
    to_tile,
)

log = logging.getLogger(__name__)
STATIC = Path(__file__).parent / "static"
#: Tile buffer, tile units: features this far outside a tile are still in it.
BUFFER = 64


def _json(data, status: int = 200) -> JSONResponse:
    return JSONResponse(_clean(data), status_code=status)


def _clean(v):
    """JSON-safe values: NaN and infinities as null, numpy scalars as Python's."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _bad(message: str, status: int = 400) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _number(params, name: str, kind=float, default=None):
    v = params.get(name)
    if v is None or v == "":
        if default is not None:
            return default
        raise InputError(f"{name}: missing; give it as a number")
    try:
        x = kind(v)
    except ValueError:
        raise InputError(f"{name}={v!r}: give a number") from None
    if isinstance(x, float) and not math.isfinite(x):
        raise InputError(f"{name}={v!r}: give a finite number")
    return x


def _key(params) -> tuple[int, int, float, float]:
    return (_number(params, "survey_id", int), _number(params, "lane", int),
            _number(params, "section_m"), _number(params, "s_start_m"))


class MapServer:
    """The routes' state: the network, its regions in Web Mercator and the settings."""

    def __init__(self, network: NetworkView, cfg: MapConfig, *, basemap: str | None = None):
        self.network = network
        self.cfg = cfg
        self.basemap = basemap
        self._regions: dict = {}
        self._raster_names_of: dict = {}

    # -- helpers ---------------------------------------------------------------------

    def _section_m(self, params) -> float:
        lengths = self.network.index.lengths
        default = lengths[0] if lengths else 10.0
        v = _number(params, "section_m", float, default)
        if lengths and not any(abs(v - L) < 1e-6 for L in lengths):
            raise InputError(f"section_m={v:g}: the database has sections of "
                             f"{', '.join(f'{L:g}' for L in lengths)} m")
        return v

    def regions_of(self, survey_id: int):
        """A survey's deformation regions in 3857 with their bounding boxes (cached)."""
        if survey_id not in self._regions:
            out = []
            for g, props in runs.regions(self._folder(survey_id)):
                g3 = shapely.transform(g, self.network.to_3857)
                props = {k: v for k, v in props.items() if isinstance(v, (int, float, str))}
                props["survey_id"] = survey_id
                out.append((g3, g3.bounds, props))
            self._regions[survey_id] = out
        return self._regions[survey_id]

    def _folder(self, survey_id: int) -> Path | None:
        f = self.network.folder(survey_id)
        return f if f is not None and f.is_dir() else None

    # -- routes ----------------------------------------------------------------------

    async def page(self, request):
        html = (STATIC / "index.html").read_text(encoding="utf-8")
        return HTMLResponse(html)

    def info(self, request):
        self._refresh()
        data = self.network.info()
        data["classes"] = {m: c for m, c in classes(self.cfg).items()
                           if m in data["measures"]}
        data["outline_zoom"] = self.cfg.outline_zoom
        data["basemap"] = self.basemap
        return _json(data)

    def tile(self, request):
        p = request.path_params
        try:
            z, x, y = check_tile(p["z"], p["x"], p["y"])
            self._refresh()
            section_m = self._section_m(request.query_params)
            shown = self.network.shown_surveys(request.query_params.get("as_of"))
        except InputError as exc:
            return _bad(str(exc))
        data = self.tile_bytes(z, x, y, shown, section_m)
        return Response(data, media_type="application/vnd.mapbox-vector-tile",
                        headers={"Cache-Control": "no-cache"})

    def tile_bytes(self, z: int, x: int, y: int, shown, section_m: float) -> bytes:
        """The MVT of tile (z, x, y): sections (outlines or lines) and regions."""
        if not shown:  # as of a date before every survey
            return b""
        bounds = tile_bounds(z, x, y)
        pad = (bounds[2] - bounds[0]) * BUFFER / 4096
        box = (bounds[0] - pad, bounds[1] - pad, bounds[2] + pad, bounds[3] + pad)
        net = self.network
        if z >= self.cfg.outline_zoom:
            if net.kind == "postgis":
                layer = net.mvt_sections(z, x, y, shown, section_m)
            else:
                # outlines reaching into the tile and its buffer (as ST_AsMVTGeom keeps)
                near = shapely.box(*box)
                feats = [(None, props, polygon_parts(g, bounds))
                         for g, props in net.section_polygons(box, shown, section_m)
                         if g.intersects(near)]
                layer = encode_layer("sections", feats, kind="polygon")
        else:
            lat = math.degrees(math.atan(math.sinh(math.pi * (1 - 2 * (y + 0.5) / (1 << z)))))
            group = self._group(z, lat, section_m)
            layer = encode_layer("sections", self._lines(net.overview(shown, section_m, group),
                                                         box, bounds), kind="line")
        regions = []
        if z >= self.cfg.outline_zoom - 4:
            for sid, sb in net.survey_bounds(shown).items():
                if not _overlaps(sb, box):
                    continue  # (a region lies on its survey's road)
                for g, bb, props in self.regions_of(sid):
                    if _overlaps(bb, box):
                        regions.append((None, props, polygon_parts(g, bounds)))
        return layer + encode_layer("regions", regions, kind="polygon")

    def _refresh(self) -> None:
        if self.network.refresh():
            self._regions.clear()
            self._raster_names_of.clear()
            self.warm()

    def _group(self, z: int, lat_deg: float, section_m: float) -> int:
        """Sections a line of zoom ``z`` merges: a power of two, the line at least
        ``map.overview_px`` pixels long."""
        piece_m = self.cfg.overview_px * metres_per_pixel(z, lat_deg)
        return 1 << max(0, math.ceil(math.log2(max(piece_m / section_m, 1.0))))

    def warm(self) -> None:
        """Build the lines of every zoom below the outlines for the first view (each
        road's latest survey, the shortest sections), so that no first tile waits."""
        net = self.network
        if not len(net.index) or net.index.y.size == 0:
            return
        lat = float(np.degrees(2 * np.arctan(np.exp(np.median(net.index.y) / 6378137.0))
                               - np.pi / 2))
        shown, section_m = net.shown_surveys(), net.index.lengths[0]
        for z in range(self.cfg.outline_zoom):
            net.overview(shown, section_m, self._group(z, lat, section_m))

    def _lines(self, ov, box, bounds):
        """The overview's lines in ``box`` as MVT features (tile coordinates)."""
        bb = ov.bbox
        hit = np.flatnonzero((bb[:, 0] <= box[2]) & (bb[:, 2] >= box[0]) &
                             (bb[:, 1] <= box[3]) & (bb[:, 3] >= box[1]))
        if not len(hit):
            return []
        ix = ov.index
        pts = np.concatenate([np.arange(ov.first[k], ov.first[k + 1]) for k in hit])
        xy = to_tile(np.column_stack([ix.x[ov.points[pts]], ix.y[ov.points[pts]]]), bounds)
        at = np.r_[0, np.cumsum(ov.first[hit + 1] - ov.first[hit])]
        feats = []
        for j, k in enumerate(hit.tolist()):
            i0 = ov.members[ov.start[k]]
            i1 = ov.members[ov.start[k + 1] - 1]
            props = {"survey_id": int(ix.survey_id[i0]), "road": ix.road[i0],
                     "date": ix.date[i0], "lane": int(ix.lane[i0]),
                     "section_m": float(ix.section_m[i0]), "s_start_m": float(ix.s_start_m[i0]),
                     "s_end_m": float(ix.s_end_m[i1]),
                     "sections": int(ov.start[k + 1] - ov.start[k])}
            for m, v in ov.worst.items():
                props[m] = float(v[k])
            feats.append((None, props, [xy[at[j]:at[j + 1]]]))
        return feats

    def sections(self, request):
        """Sections whose centre lies in a bbox (degrees)."""
        q = request.query_params
        try:
            w, s, e, n = check_bbox(q.get("bbox", ""))
            self._refresh()
            section_m = self._section_m(q)
            shown = self.network.shown_surveys(q.get("as_of"))
            limit = _number(q, "limit", int, 10000)
        except InputError as exc:
            return _bad(str(exc))
        net = self.network
        ix = net.index
        sel = net.selection(shown, section_m, ix)
        lon, lat = _lonlat(ix.x[sel], ix.y[sel])
        inside = sel[(lon >= w) & (lon <= e) & (lat >= s) & (lat <= n)]
        return _json({"count": int(len(inside)),
                      "sections": [net.properties(i, ix) for i in inside[:max(0, limit)]]})

    def _found(self, request):
        """(the row of the section the query's key names, None), or (None, the error
        response: 400 for a bad key, 404 where there is no such section)."""
        try:
            return self.network.section_row(*_key(request.query_params)), None
        except InputError as exc:
            return None, _bad(str(exc))
        except LookupError as exc:
            return None, _bad(str(exc), 404)

    def section(self, request):
        row, error = self._found(request)
        if error is not None:
            return error
        flags = [f for f in str(row.get("flags") or "").split(";") if f]
        measures = {k: {"value": v, "unit": unit_of(k)} for k, v in row.items()
                    if isinstance(v, (int, float)) and k not in ("survey_id", "lane")}
        trend = self.network.trend(row["road"], row["lane"], row["section_m"],
                                   row["s_common_start_m"])
        return _json({"survey_id": row["survey_id"], "road": row["road"],
                      "date": row["date"], "lane": row["lane"],
                      "condition": row.get("condition"), "flags": flags,
                      "measures": measures, "trend": trend})

    def transverse(self, request):
        row, error = self._found(request)
        if error is not None:
            return error
        sid, lane, section_m, s0 = _key(request.query_params)
        prof = runs.transverse(self._folder(sid), lane=lane, section_m=section_m,
                               s_start_m=s0)
        return _json(dict(prof, survey_id=sid, lane=lane, section_m=section_m,
                          s_start_m=s0))

    def history(self, request):
        row, error = self._found(request)
        if error is not None:
            return error
        rows = self.network.history(row["road"], row["lane"], row["section_m"],
                                    row["s_common_start_m"])
        return _json({"road": row["road"], "lane": row["lane"],
                      "section_m": row["section_m"],
                      "s_common_start_m": row["s_common_start_m"],
                      "surveys": [{"survey_id": r["survey_id"], "date": r["date"],
                                   "measures": {m: r.get(m) for m in self._history_measures()}}
                                  for r in rows],
                      "trend": _trend_lines(rows, self._history_measures())})

    def _history_measures(self):
        return [m for m in ("rut_max_mm", "mri_m_per_km", "iri_right_m_per_km",
                            "iri_left_m_per_km", "mci", "distress_level_pct",
                            "deformation_area_pct") if m in self.network.index.values]

    def longitudinal(self, request):
        q = request.query_params
        try:
            sid, lane = _number(q, "survey_id", int), _number(q, "lane", int)
            if sid not in {int(v) for v in self.network.index.survey_id}:
                return _bad(f"survey_id={sid}: no such survey", 404)
        except InputError as exc:
            return _bad(str(exc))
        prof = runs.longitudinal(self._folder(sid), lane=lane)
        lengths = self.network.index.lengths
        iri = {}
        for L in lengths:
            rows = self.network.sections_of(sid, lane, L)
            iri[f"{L:g}"] = [{"s_start_m": r["s_start_m"], "s_end_m": r["s_end_m"],
                              "iri_right_m_per_km": r.get("iri_right_m_per_km"),
                              "iri_left_m_per_km": r.get("iri_left_m_per_km"),
                              "mri_m_per_km": r.get("mri_m_per_km")} for r in rows]
        return _json(dict(prof, survey_id=sid, lane=lane, iri=iri))

    def _raster_names(self, survey_id: int) -> list[str]:
        if survey_id not in self._raster_names_of:
            self._raster_names_of[survey_id] = runs.rasters(self._folder(survey_id))
        return self._raster_names_of[survey_id]

    def rasters(self, request):
        """The raster layers the shown surveys have."""
        try:
            self._refresh()
            shown = self.network.shown_surveys(request.query_params.get("as_of"))
        except InputError as exc:
            return _bad(str(exc))
        names = {n for sid in shown for n in self._raster_names(sid)}
        return _json({"rasters": [{"name": n, "about": runs.RASTERS[n][1],
                                   "tiles": f"/rasters/{n}/{{z}}/{{x}}/{{y}}.png"}
                                  for n in runs.RASTERS if n in names]})

    def raster(self, request):
        """A PNG tile of raster ``name`` of the shown surveys it reaches, each drawn over
        the ones before; 204 where none reaches the tile."""
        p = request.path_params
        try:
            z, x, y = check_tile(p["z"], p["x"], p["y"])
            shown = self.network.shown_surveys(request.query_params.get("as_of"))
        except InputError as exc:
            return _bad(str(exc))
        name = p["name"]
        if name not in runs.RASTERS:
            return _bad(f"raster {name!r}: give one of {', '.join(runs.RASTERS)}")
        bounds = tile_bounds(z, x, y)
        tiles = []
        for sid, bb in self.network.survey_bounds(shown).items():
            if _overlaps(bb, bounds) and name in self._raster_names(sid):
                img = runs.raster_tile(self._folder(sid), name, bounds)
                if img is not None:
                    tiles.append(img)
        if not tiles:
            return Response(status_code=204)
        return Response(runs.over(tiles), media_type="image/png")


def _overlaps(a, b) -> bool:
    """Whether boxes (xmin, ymin, xmax, ymax) ``a`` and ``b`` meet."""
    return a[0] <= b[2] and a[2] >= b[0] and a[1] <= b[3] and a[3] >= b[1]


def _lonlat(x, y):
    lon = np.degrees(x / 6378137.0)
    lat = np.degrees(2 * np.arctan(np.exp(y / 6378137.0)) - np.pi / 2)
    return lon, lat


def _trend_lines(rows, measures) -> dict:
    """Per measure: the least-squares rate per year over the surveys and the line's ends."""
    from datetime import date as Date

    if not rows:
        return {}
    t0 = Date.fromisoformat(rows[0]["date"])
    years = np.array([(Date.fromisoformat(r["date"]) - t0).days / 365.25 for r in rows])
    out = {}
    for m in measures:
        v = np.array([r.get(m) if r.get(m) is not None else np.nan for r in rows], float)
        ok = np.isfinite(v)
        if ok.sum() >= 2 and np.ptp(years[ok]) > 0:
            slope, icpt = np.polyfit(years[ok], v[ok], 1)
            out[m] = {"per_year": float(slope),
                      "from": {"date": rows[0]["date"], "value": float(icpt)},
                      "to": {"date": rows[-1]["date"],
                             "value": float(icpt + slope * years[-1])}}
    return out


def listen(host: str = "127.0.0.1", port: int = 8000) -> socket.socket:
    """A listening socket for the server on ``host``:``port`` (0: any free port), with
    Nagle's algorithm off: a tile's body is sent with its headers, not 40 ms after them
    (the peer's delayed acknowledgement). InputError where it cannot listen there."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
        sock.listen(128)  # connections wait from now on, before the server's loop runs
    except OSError as exc:
        sock.close()
        raise InputError(f"--host {host} --port {port}: cannot listen there "
                         f"({exc.strerror}); choose another port (--port 0: any)") from None
    return sock


def create_app(network: NetworkView, cfg: MapConfig | None = None, *,
               basemap: str | None = None) -> Starlette:
    """The Starlette application serving ``network``."""
    srv = MapServer(network, cfg or MapConfig(), basemap=basemap)
    srv.warm()
    routes = [
        Route("/", srv.page),
        Route("/api/info", srv.info),
        Route("/tiles/{z}/{x}/{y}.pbf", srv.tile),
        Route("/api/sections", srv.sections),
        Route("/api/section", srv.section),
        Route("/api/section/transverse", srv.transverse),
        Route("/api/section/history", srv.history),
        Route("/api/longitudinal", srv.longitudinal),
        Route("/api/rasters", srv.rasters),
        Route("/rasters/{name}/{z}/{x}/{y}.png", srv.raster),
        Mount("/static", app=StaticFiles(directory=STATIC), name="static"),
    ]
    app = Starlette(routes=routes)
    app.state.server = srv
    return app

