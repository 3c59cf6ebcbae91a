"""The real Amsterdam mobile-mapping tiles: how much road their passes share, and what
``roadmetry run`` reads on the bundled tile.

    python bench/bench_real_tiles.py                       # the bundled tile
    python bench/bench_real_tiles.py TILE.laz [TILE.laz ...] --no-run

Passes: the points split at gaps of ``--gap-s`` (60 s) or more in GPS time, bursts of
fewer than 1000 points left out; per pass the 1 m x 1 m map cells holding its 'Road'
points (label 1), and per pair of passes the cells both hold (m2): what a pass-to-pass
repeatability figure could rest on. Then (unless ``--no-run``) the bundled tile is run on
its digitised centreline with the lanes given, with the road reference curved across the
lane (the default) and plane across, and each 10 m section's deformed area printed. One
line of JSON per tile and per run.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import laspy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TILE = ROOT / "examples" / "amsterdam" / "road_ground_labelled_2293_9698.laz"
CENTRELINE = ROOT / "examples" / "amsterdam" / "centreline_2293_9698.geojson"


def pass_overlap(path, gap_s: float = 60.0, min_points: int = 1000) -> dict:
    las = laspy.read(path)
    t = np.asarray(las.gps_time)
    order = np.argsort(t)
    cuts = np.flatnonzero(np.diff(t[order]) >= gap_s) + 1
    road = np.asarray(las.label) == 1 if "label" in las.point_format.dimension_names else \
        np.ones(len(t), dtype=bool)
    x, y = np.floor(np.asarray(las.x)).astype(np.int64), np.floor(np.asarray(las.y)).astype(np.int64)
    cells = []
    for part in np.split(order, cuts):
        if len(part) >= min_points:
            sel = part[road[part]]
            cells.append(set(zip(x[sel].tolist(), y[sel].tolist())))
    shared = {f"{i}-{j}": len(cells[i] & cells[j]) for i in range(len(cells))
              for j in range(i + 1, len(cells))}
    return {"tile": Path(path).name, "points": len(t), "passes": len(cells),
            "road_m2_per_pass": [len(c) for c in cells], "shared_road_m2": shared}


def deformed_area(setting: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        subprocess.run([sys.executable, "-m", "roadmetry.cli", "run", str(TILE), "--path",
                        str(CENTRELINE), "--crs", "EPSG:7415", "--lanes=-5.4,-3.0,-0.7", "-o",
                        str(out), "--set", setting], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        with open(out / "sections.csv", encoding="utf-8") as fh:
            rows = [r for r in csv.DictReader(fh) if float(r["section_m"]) == 10]
    return {"tile": TILE.name, "setting": setting,
            "deformation_area_pct": {f"lane {r['lane']} {float(r['s_start_m']):.0f} m":
                                     r["deformation_area_pct"] for r in rows}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("tiles", nargs="*", default=[str(TILE)])
    ap.add_argument("--gap-s", type=float, default=60.0)
    ap.add_argument("--no-run", action="store_true")
    a = ap.parse_args(argv)
    for tile in a.tiles:
        print(json.dumps(pass_overlap(tile, a.gap_s)), flush=True)
    if not a.no_run:
        for setting in ("reference.across=quadratic", "reference.across=plane"):
            print(json.dumps(deformed_area(setting)), flush=True)


if __name__ == "__main__":
    main()
