"""Fuzzing the readers: thousands of seeded mutations of small valid LAS, LAZ, PLY, PCD,
E57, text-cloud, ERD and profile-CSV files (bytes overwritten, header fields set to random
integers, cut short, blocks repeated), each read in full. Only roadmetry's own errors may
come out (no traceback of another kind, no Rust panic, no MemoryError), and no case may take
longer than its time limit. The mutations run in a child process with its address space
capped, so that a reader allocating for a damaged count fails there rather than swapping."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
#: Cases per format (about 7000 in all; well under a minute here).
CASES = {"las": 2000, "laz": 2000, "ply": 600, "pcd": 600, "e57": 300, "xyz": 500,
         "erd": 600, "csv": 600}
#: Seconds any one case may take.
CASE_LIMIT_S = 3.0

DRIVER = r'''
import json, resource, signal, struct, sys, time
from pathlib import Path
import numpy as np

resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))
from roadmetry.errors import RoadmetryError
from roadmetry.io import iter_points, open_cloud
from roadmetry.io.pcd import write_pcd
from roadmetry.io.profile import Profile, read_profile, write_erd, write_profile_csv

kind, cases, limit, folder = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), Path(sys.argv[4])
rng = np.random.default_rng(20261222 + sum(map(ord, kind)))
n = 300
x, y, z = rng.uniform(0, 20, n), rng.uniform(0, 20, n), rng.uniform(0, 1, n)


def base_files():
    import laspy

    out = []
    for version, fmt in (("1.2", 3), ("1.4", 6)):
        h = laspy.LasHeader(point_format=fmt, version=version)
        h.scales = np.array([0.001] * 3)
        h.add_extra_dims([laspy.ExtraBytesParams("label", np.uint8)])
        if version == "1.4":
            h.add_crs(__import__("pyproj").CRS.from_epsg(28992))
        las = laspy.LasData(h)
        las.x, las.y, las.z = x, y, z
        las.intensity = rng.integers(0, 60000, n)
        las.label = rng.integers(0, 5, n)
        if kind in ("las", "laz"):
            p = folder / f"base{fmt}.{kind}"
            las.write(p)
            out.append(p)
    if kind == "ply":
        for fmt in ("ascii", "binary_little_endian"):
            p = folder / f"base_{fmt}.ply"
            head = (f"ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty double x\n"
                    "property double y\nproperty double z\nproperty uchar intensity\n"
                    "end_header\n").encode()
            if fmt == "ascii":
                body = "".join(f"{a:.4f} {b:.4f} {c:.4f} 7\n" for a, b, c in zip(x, y, z))
                p.write_bytes(head + body.encode())
            else:
                rec = np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"),
                                         ("i", "u1")])
                rec["x"], rec["y"], rec["z"] = x, y, z
                p.write_bytes(head + rec.tobytes())
            out.append(p)
    if kind == "pcd":
        p = folder / "base.pcd"
        write_pcd(p, {"x": x.astype(np.float32), "y": y.astype(np.float32),
                      "z": z.astype(np.float32), "intensity": rng.random(n).astype(np.float32)})
        out.append(p)
        q = folder / "base_ascii.pcd"
        q.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                     f"WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA ascii\n" +
                     "".join(f"{a:.3f} {b:.3f} {c:.3f}\n" for a, b, c in zip(x, y, z)))
        out.append(q)
    if kind == "e57":
        import pye57

        p = folder / "base.e57"
        with pye57.E57(str(p), mode="w") as e:
            e.write_scan_raw({"cartesianX": x, "cartesianY": y, "cartesianZ": z})
        out.append(p)
    if kind == "xyz":
        p = folder / "base.xyz"
        p.write_text("x y z\n" + "".join(f"{a:.3f} {b:.3f} {c:.3f}\n" for a, b, c in
                                         zip(x, y, z)))
        out.append(p)
    d = np.arange(400) * 0.25
    prof = Profile(d, (np.cumsum(rng.normal(0, 1e-3, 400)),
                       np.cumsum(rng.normal(0, 1e-3, 400))), ("left", "right"))
    if kind == "erd":
        p = folder / "base.erd"
        write_erd(p, prof)
        out.append(p)
    if kind == "csv":
        p = folder / "base.csv"
        write_profile_csv(p, prof)
        out.append(p)
    return out


def mutate(data: bytes) -> bytes:
    b = bytearray(data)
    how = rng.integers(0, 5)
    if how == 0:  # a few bytes anywhere
        for _ in range(rng.integers(1, 5)):
            b[rng.integers(0, len(b))] = rng.integers(0, 256)
    elif how == 1:  # a header field set to a random integer
        at = int(rng.integers(0, min(len(b) - 8, 400)))
        size = int(rng.choice([1, 2, 4, 8]))
        value = int(rng.choice([0, 1, 255, 65535, 2**31 - 1, 2**32 - 1,
                                int(rng.integers(0, 2**32))]))
        b[at:at + size] = (value % (1 << (8 * size))).to_bytes(size, "little")
    elif how == 2:  # cut short
        b = b[:int(rng.integers(0, len(b)))]
    elif how == 3:  # a block repeated
        at = int(rng.integers(0, len(b)))
        span = int(rng.integers(1, 200))
        b[at:at] = b[at:at + span]
    else:  # a byte in the first 400 to any value
        b[int(rng.integers(0, min(len(b), 400)))] = int(rng.integers(0, 256))
    return bytes(b)


class Timeout(BaseException):
    pass


late = []


def alarm(*_):
    late.append(True)  # (seen even where a reader's guard rewords the exception)
    raise Timeout()


signal.signal(signal.SIGALRM, alarm)
bases = base_files()
failures, worst, own = [], 0.0, 0
for k in range(cases):
    base = bases[k % len(bases)]
    p = folder / f"case{base.suffix}"
    p.write_bytes(mutate(base.read_bytes()))
    t0 = time.perf_counter()
    late.clear()
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        if kind in ("erd", "csv"):
            read_profile(p)
        else:
            reader = open_cloud(p)
            reader.info()
            for _ in iter_points(reader, chunk_points=100):
                pass
    except RoadmetryError:
        own += 1
        if late:
            failures.append((k, base.name, "took longer than the limit"))
    except Timeout:
        failures.append((k, base.name, "took longer than the limit"))
    except BaseException as exc:
        failures.append((k, base.name, f"{type(exc).__module__}.{type(exc).__name__}: "
                         f"{str(exc)[:200]}"))
        (folder / f"failure{k}{base.suffix}").write_bytes(p.read_bytes())
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    worst = max(worst, time.perf_counter() - t0)
print(json.dumps({"cases": cases, "refused": own, "failures": failures[:20],
                  "n_failures": len(failures), "worst_s": worst}))
'''


@pytest.mark.parametrize("kind", list(CASES))
def test_mutated_files_give_only_our_errors(kind, tmp_path):
    if kind == "e57":
        pytest.importorskip("pye57")
    env = dict(os.environ, NUMBA_DISABLE_JIT=os.environ.get("NUMBA_DISABLE_JIT", "0"))
    r = subprocess.run([sys.executable, "-c", DRIVER, kind, str(CASES[kind]),
                        str(CASE_LIMIT_S), str(tmp_path)], capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["n_failures"] == 0, out["failures"]
    assert out["worst_s"] <= CASE_LIMIT_S
    # the mutations do damage: most are refused, the rest read
    assert out["refused"] >= 0.2 * CASES[kind], out
