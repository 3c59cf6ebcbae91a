# SPDX-License-Identifier: BSD-3-Clause
"""Every output of `roadmetry run`, `map` and `photo` against those of another revision.

Runs the same commands with the code of this working tree and with that of a git revision
(checked out into a temporary worktree, imported from its ``src/``), each in its own folder
with the same relative paths, and compares every file they write:

* text files (CSV, ERD, GeoJSON, YAML, TUM, HTML) line for line, JSON value for value (floats
  to 12 significant digits), with the measured times and speeds (keys and columns holding
  ``seconds``, ``odometry_scans_per_s``) and ``log.txt`` left out;
* GeoTIFFs band for band (NaN equal to NaN) with their tags; LAS/LAZ dimension for
  dimension; GeoPackages layer for layer (fields and geometries); anything else byte for byte.

The cases: ``demo`` (mobile mapping), ``vlp16`` (the demo road by the car-roof VLP-16, four
passes, aligned), ``street`` (the mapping street's raw VLP-16 scans of one pass with its GNSS
track: ``roadmetry run`` maps them first, then runs), ``photo`` (the photo-street-short
survey's rendered images with their true poses and ground control: ``roadmetry run``
reconstructs first, then runs).

    python bench/check_unchanged.py --ref 0a8ff8e            # all cases
    python bench/check_unchanged.py --ref 0a8ff8e demo vlp16

Exit 0 when every file is the same, 1 otherwise (each difference listed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "tests" / "data" / "scenarios"

#: name -> the commands, each the arguments of ``roadmetry`` (run in the case's folder)
CASES = {
    "demo": [["simulate", "demo", "-o", "sim"],
             ["run", "sim/cloud.laz", "--path", "sim/centreline.csv", "-o", "run"]],
    "vlp16": [["simulate", "demo", "--sensor", "vlp16", "-o", "sim"],
              ["run", "sim/cloud.laz", "--path", "sim/centreline.csv", "-o", "run"]],
    "street": [["simulate", str(SCENARIOS / "mapping-street.yaml"), "--raw-scans", "-o", "sim"],
               ["run", "sim/scans/pass1", "--gnss", "sim/trajectories/pass1_gnss.txt",
                "--crs", "EPSG:28992", "-o", "run"]],
    "photo": [["simulate", "photo-street-short", "-o", "sim"],
              ["run", "sim/images", "--poses", "sim/cameras_true.csv", "--gcp", "sim/gcps.csv",
               "--crs", "EPSG:28992", "-o", "run"]],
}

TEXT = {".csv", ".erd", ".geojson", ".yaml", ".tum", ".txt", ".html", ".md"}


def run_case(src: Path, name: str, folder: Path) -> None:
    """The case's commands with the package imported from ``src``."""
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(src))
    for args in CASES[name]:
        cmd = [sys.executable, "-c", "import sys; from roadmetry.cli import main; "
               "sys.argv[0] = 'roadmetry'; main()", *args]
        r = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{src}: roadmetry {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    probe = subprocess.run([sys.executable, "-c", "import roadmetry; print(roadmetry.__file__)"],
                           env=env, capture_output=True, text=True).stdout.strip()
    if not probe.startswith(str(src)):
        raise SystemExit(f"the package came from {probe}, not from {src}")


#: columns and keys that hold a measured speed rather than a result
TIMED = ("odometry_scans_per_s",)


def _timed(key: str) -> bool:
    return "seconds" in key or key in TIMED


def _same_json(a, b) -> bool:
    """Equal, with measured times left out and floats equal to 12 significant digits (the
    odometry's threads may sum in another order: 0.0186764729522605 against ...0523)."""
    if isinstance(a, dict) and isinstance(b, dict):
        ka = {k for k in a if not _timed(k)}
        return ka == {k for k in b if not _timed(k)} and all(_same_json(a[k], b[k]) for k in ka)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_json(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, (int, float)):
        return a == b or abs(a - b) <= 1e-12 * max(abs(a), abs(b))
    return a == b


def _untimed_csv(lines: list[str]) -> list[str]:
    """CSV lines without their timed columns (none: as they are)."""
    if not lines:
        return lines
    head = lines[0].split(",")
    keep = [i for i, h in enumerate(head) if not _timed(h)]
    if len(keep) == len(head):
        return lines
    return [",".join(f for i, f in enumerate(line.split(",")) if i in keep) for line in lines]


def _arrays_equal(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind == "f":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def same_file(a: Path, b: Path) -> str | None:
    """None when ``a`` and ``b`` hold the same outputs, else what differs."""
    ext = a.suffix.lower()
    if a.name == "log.txt":
        return None
    if ext == ".json":
        same = _same_json(json.loads(a.read_text()), json.loads(b.read_text()))
        return None if same else "JSON values differ"
    if ext in TEXT:
        la, lb = (p.read_text().splitlines() for p in (a, b))
        if ext == ".csv":
            la, lb = _untimed_csv(la), _untimed_csv(lb)
        if la == lb:
            return None
        i = next((i for i, (x, y) in enumerate(zip(la, lb)) if x != y), min(len(la), len(lb)))
        show = (la[i] if i < len(la) else "<end>")[:120], (lb[i] if i < len(lb) else "<end>")[:120]
        return f"line {i + 1}: {show[0]!r} != {show[1]!r}"
    if ext in (".tif", ".tiff"):
        import rasterio

        with rasterio.open(a) as ra, rasterio.open(b) as rb:
            if ra.count != rb.count or ra.transform != rb.transform or ra.crs != rb.crs:
                return "raster layout differs"
            if ra.tags() != rb.tags() or ra.descriptions != rb.descriptions:
                return "raster tags differ"
            for k in range(1, ra.count + 1):
                if not _arrays_equal(ra.read(k), rb.read(k)):
                    return f"band {k} ({ra.descriptions[k - 1]}) differs"
        return None
    if ext in (".las", ".laz"):
        import laspy

        pa, pb = laspy.read(a), laspy.read(b)
        da, db = list(pa.point_format.dimension_names), list(pb.point_format.dimension_names)
        if da != db or len(pa.points) != len(pb.points):
            return "point layout differs"
        for d in da:
            if not _arrays_equal(pa[d], pb[d]):
                return f"dimension {d} differs"
        return None
    if ext == ".gpkg":
        import pyogrio
        from pyogrio.raw import read

        la, lb = (sorted(map(tuple, pyogrio.list_layers(p))) for p in (a, b))
        if la != lb:
            return f"layers differ: {la} != {lb}"
        for layer, _ in la:
            ra, rb = read(a, layer=layer), read(b, layer=layer)
            if ra[0]["fields"].tolist() != rb[0]["fields"].tolist():
                return f"layer {layer}: fields differ"
            ga, gb = ra[2], rb[2]
            if (ga is None) != (gb is None) or (ga is not None and list(ga) != list(gb)):
                return f"layer {layer}: geometries differ"
            for i, (x, y) in enumerate(zip(ra[3], rb[3])):
                if x.dtype == object:
                    if list(x) != list(y):
                        return f"layer {layer}: field {ra[0]['fields'][i]} differs"
                elif not _arrays_equal(x, y):
                    return f"layer {layer}: field {ra[0]['fields'][i]} differs"
        return None
    return None if a.read_bytes() == b.read_bytes() else "bytes differ"


def compare(a: Path, b: Path) -> list[str]:
    fa = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    fb = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    problems = [f"only in the reference: {p}" for p in sorted(fa - fb)]
    problems += [f"only in this tree: {p}" for p in sorted(fb - fa)]
    for p in sorted(fa & fb):
        why = same_file(a / p, b / p)
        if why:
            problems.append(f"{p}: {why}")
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", help=f"of {', '.join(CASES)} (default: all)")
    ap.add_argument("--ref", required=True, help="the git revision to compare against")
    ap.add_argument("--work", type=Path, default=ROOT / "bench" / "out" / "unchanged",
                    help="where the outputs go (the reference's are kept and reused)")
    args = ap.parse_args()
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; choose from {', '.join(CASES)}")
    rev = subprocess.run(["git", "rev-parse", "--short", args.ref], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            for name in args.cases or list(CASES):
                ref_out = args.work / f"ref-{rev}" / name
                if not (ref_out / ".done").exists():
                    run_case(tree / "src", name, ref_out)
                    (ref_out / ".done").write_text("")
                new_out = args.work / "tree" / name
                if new_out.exists():
                    subprocess.run(["rm", "-rf", str(new_out)], check=True)
                run_case(ROOT / "src", name, new_out)
                (new_out / ".done").write_text("")
                problems = compare(ref_out, new_out)
                n = sum(1 for p in new_out.rglob("*") if p.is_file()) - 1
                print(f"{name}: {n} files, " + ("all the same" if not problems else
                                                 f"{len(problems)} differ"))
                for p in problems:
                    print("   ", p)
                bad += bool(problems)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           capture_output=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
