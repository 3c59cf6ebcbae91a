"""Readers: real files, every LAS version and dimension, PLY/PCD/text/E57 encodings."""

import struct

import laspy
import numpy as np
import pytest
from conftest import AMSTERDAM, AUTZEN, POTHOLE, VLP16_PCD

from roadmetry.errors import CRSError, FormatError, InputError
from roadmetry.io import iter_points, open_cloud
from roadmetry.io.crs import unit_factor

# ----------------------------------------------------------------------------- real files


def test_amsterdam_laz_with_label_extra_dimension():
    reader = open_cloud(AMSTERDAM, crs="EPSG:7415")
    info = reader.info()
    assert info.point_count == 293_074
    assert "label" in info.dimensions and "gps_time" in info.dimensions
    assert info.crs.to_epsg() == 7415 and info.xy_unit_m == 1.0 and info.z_unit_m == 1.0
    pts = reader.read()
    assert len(pts) == 293_074
    assert int((pts.attrs["label"] == 1).sum()) == 142_048  # PROVENANCE.txt: 142,048 road points
    assert pts.x.min() >= 114650.0 and pts.x.max() <= 114700.0
    assert pts.z.min() == pytest.approx(-1.23, abs=0.01)
    assert {"red", "green", "blue", "intensity"} <= set(pts.attrs)


def test_autzen_crs_in_feet_is_converted_to_metres():
    reader = open_cloud(AUTZEN)
    info = reader.info()
    assert info.crs is not None and "Lambert" in info.crs.name
    assert info.xy_unit_m == pytest.approx(0.3048) and info.z_unit_m == pytest.approx(0.3048)
    pts = reader.read()
    raw = laspy.read(AUTZEN)  # the file's own numbers, in feet
    np.testing.assert_allclose(pts.x, np.asarray(raw.x) * 0.3048)
    np.testing.assert_allclose(pts.z, np.asarray(raw.z) * 0.3048)
    classes, counts = np.unique(pts.attrs["classification"], return_counts=True)
    assert dict(zip(classes.tolist(), counts.tolist())) == {1: 83_893, 2: 26_107}
    assert pts.z.min() == pytest.approx(406.26 * 0.3048, abs=1e-6)


def test_pothole_cast_ply_in_millimetres():
    header = POTHOLE.read_bytes()[:400].decode("ascii", "replace")
    count = int(header.split("element vertex ")[1].split()[0])
    reader = open_cloud(POTHOLE, units="mm")
    pts = reader.read()
    assert len(pts) == count == reader.info().point_count
    assert {"red", "green", "blue"} <= set(pts.attrs)
    # Depth of the cast above its base, now in metres: a few centimetres.
    assert 0.01 < np.ptp(pts.z) < 0.05
    body = POTHOLE.read_bytes()[POTHOLE.read_bytes().index(b"end_header\n") + 11:]
    x0, y0, z0 = struct.unpack_from("<fff", body, 0)
    assert (pts.x[0], pts.y[0], pts.z[0]) == pytest.approx((x0 / 1000, y0 / 1000, z0 / 1000))


def test_vlp16_pcd_binary():
    reader = open_cloud(VLP16_PCD)
    pts = reader.read()
    assert len(pts) == 14_831
    assert {"intensity", "ring", "distance", "time"} <= set(pts.attrs)
    raw = VLP16_PCD.read_bytes()
    body = raw[raw.index(b"DATA binary\n") + 12:]
    # x y z float32, intensity u8, return_type u8, channel u16, azimuth, elevation, distance f4,
    # time_stamp u32: 32 bytes a point.
    x, y, z, inten, _, ring, _, _, dist, _ = struct.unpack_from("<fffBBHfffI", body, 32 * 100)
    assert (pts.x[100], pts.y[100], pts.z[100]) == pytest.approx((x, y, z))
    assert pts.attrs["ring"][100] == ring and pts.attrs["intensity"][100] == inten
    assert np.hypot(np.hypot(pts.x[100], pts.y[100]), pts.z[100]) == pytest.approx(dist, abs=1e-3)
    assert pts.attrs["ring"].max() == 15


def test_chunked_reading_equals_whole():
    reader = open_cloud(AUTZEN)
    whole = reader.read()
    parts = list(reader.chunks(7_000))
    assert len(parts) == 16 and max(len(p) for p in parts) == 7_000
    np.testing.assert_array_equal(np.concatenate([p.x for p in parts]), whole.x)
    np.testing.assert_array_equal(np.concatenate([p.attrs["gps_time"] for p in parts]),
                                  whole.attrs["gps_time"])


# ----------------------------------------------------------------------------- LAS versions


def _las(version, point_format, n=500, *, extra=True, crs=None, rng=None):
    rng = rng or np.random.default_rng(0)
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([1000.0, 2000.0, 0.0])
    if extra:
        header.add_extra_dims([laspy.ExtraBytesParams("label", np.uint8),
                               laspy.ExtraBytesParams("reflectance_db", np.float32)])
    if crs is not None:
        header.add_crs(crs)
    las = laspy.LasData(header)
    las.x = 1000 + rng.uniform(0, 50, n)
    las.y = 2000 + rng.uniform(0, 50, n)
    las.z = rng.uniform(0, 2, n)
    las.intensity = rng.integers(0, 65535, n)
    las.classification = rng.integers(0, 20, n)
    las.point_source_id = rng.integers(0, 5, n)
    dims = set(las.point_format.dimension_names)
    if "gps_time" in dims:
        las.gps_time = np.sort(rng.uniform(0, 100, n))
    if "red" in dims:
        las.red, las.green, las.blue = (rng.integers(0, 65535, n) for _ in range(3))
    if extra:
        las.label = rng.integers(0, 10, n)
        las.reflectance_db = rng.normal(0, 1, n).astype(np.float32)
    return las


@pytest.mark.parametrize("version,fmt", [("1.2", 0), ("1.2", 3), ("1.3", 1), ("1.4", 6),
                                         ("1.4", 7), ("1.4", 8)])
@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_las_versions_and_dimensions(tmp_path, version, fmt, suffix):
    las = _las(version, fmt)
    f = tmp_path / f"p{suffix}"
    las.write(f)
    pts = open_cloud(f).read()
    np.testing.assert_allclose(pts.x, las.x)
    np.testing.assert_allclose(pts.z, las.z)
    for name in ("intensity", "classification", "point_source_id", "label", "reflectance_db"):
        np.testing.assert_array_equal(pts.attrs[name], np.asarray(las[name]))
    if fmt in (1, 3, 6, 7, 8):
        np.testing.assert_array_equal(pts.attrs["gps_time"], las.gps_time)
    if fmt in (3, 7, 8):
        np.testing.assert_array_equal(pts.attrs["red"], las.red)
    if fmt == 8:
        assert "nir" in pts.attrs


def test_las_1_0_header_is_read(tmp_path):
    # laspy writes no 1.0 files: patch the version bytes of a 1.2 point format 1 file.
    las = _las("1.2", 1, extra=False)
    f = tmp_path / "v10.las"
    las.write(f)
    raw = bytearray(f.read_bytes())
    raw[25] = 0
    f.write_bytes(bytes(raw))
    reader = open_cloud(f)
    assert reader.info().details["version"] == "1.0"
    assert len(reader.read()) == 500


@pytest.mark.parametrize("version,fmt,record", [("1.2", 3, "GeoKeyDirectoryVlr"),
                                                ("1.4", 6, "WktCoordinateSystemVlr")])
def test_us_survey_feet_from_epsg_2227(tmp_path, version, fmt, record):
    # laspy stores the CRS as GeoTIFF keys in LAS 1.2 and as WKT in LAS 1.4: both are read.
    from pyproj import CRS

    f = tmp_path / "ca.las"
    las = _las(version, fmt, crs=CRS.from_epsg(2227))
    assert record in [type(v).__name__ for v in las.header.vlrs]
    las.write(f)
    info = open_cloud(f).info()
    assert info.crs.to_epsg() == 2227
    assert info.xy_unit_m == pytest.approx(1200 / 3937, rel=1e-12)
    assert info.z_unit_m == pytest.approx(1200 / 3937, rel=1e-12)  # heights follow the CRS unit


def test_compound_crs_vertical_unit(tmp_path):
    # EPSG:7415 = RD New (m) + NAP height (m); EPSG:6360 = NAVD88 height in US survey feet
    from pyproj import CRS

    from roadmetry.io.crs import crs_units_m

    assert crs_units_m(CRS.from_epsg(7415)) == (1.0, 1.0)
    compound = CRS.from_user_input("EPSG:26910+6360")
    xy, z = crs_units_m(compound)
    assert xy == 1.0 and z == pytest.approx(1200 / 3937)


def test_crs_conflict_with_the_file_is_refused():
    with pytest.raises(CRSError, match="--crs says EPSG:7415"):
        open_cloud(AUTZEN, crs="EPSG:7415").info()


def test_geographic_crs_is_refused(tmp_path):
    with pytest.raises(CRSError, match="geographic"):
        open_cloud(AMSTERDAM, crs="EPSG:4326").info()


def test_unit_names():
    assert unit_factor("ft") == 0.3048
    assert unit_factor("mm") == 0.001
    with pytest.raises(CRSError, match="unknown length unit"):
        unit_factor("furlong")


# ----------------------------------------------------------------------------- PLY


def _ply_vertices(rng, n=300):
    v = np.zeros(n, dtype=[("x", "f8"), ("y", "f8"), ("z", "f4"), ("intensity", "u2"),
                           ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    v["x"], v["y"] = rng.uniform(0, 10, n), rng.uniform(0, 10, n)
    v["z"] = rng.uniform(-1, 1, n)
    v["intensity"] = rng.integers(0, 1000, n)
    v["red"], v["green"], v["blue"] = (rng.integers(0, 255, n) for _ in range(3))
    return v


def _ply_header(fmt, n):
    return (f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {n}\nproperty double x\n"
            "property double y\nproperty float z\nproperty ushort intensity\nproperty uchar red\n"
            "property uchar green\nproperty uchar blue\nelement face 0\n"
            "property list uchar int vertex_indices\nend_header\n").encode()


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_ply_encodings(tmp_path, rng, fmt):
    v = _ply_vertices(rng)
    f = tmp_path / "c.ply"
    if fmt == "ascii":
        rows = "\n".join(" ".join(repr(float(x)) if i < 3 else str(int(x)) for i, x in
                                  enumerate(r)) for r in v.tolist())
        f.write_bytes(_ply_header(fmt, len(v)) + rows.encode() + b"\n")
    else:
        order = "<" if fmt.endswith("little_endian") else ">"
        f.write_bytes(_ply_header(fmt, len(v)) + v.astype(v.dtype.newbyteorder(order)).tobytes())
    chunks = list(open_cloud(f).chunks(128))
    assert [len(c) for c in chunks] == [128, 128, 44]
    pts = open_cloud(f).read()
    np.testing.assert_allclose(pts.x, v["x"])
    np.testing.assert_allclose(pts.z, v["z"], rtol=1e-6)
    np.testing.assert_array_equal(pts.attrs["red"], v["red"])
    np.testing.assert_array_equal(pts.attrs["intensity"], v["intensity"])


def test_truncated_binary_ply(tmp_path, rng):
    v = _ply_vertices(rng)
    f = tmp_path / "cut.ply"
    f.write_bytes(_ply_header("binary_little_endian", len(v)) + v.tobytes()[:-100])
    with pytest.raises(FormatError, match="truncated"):
        open_cloud(f).read()


# ----------------------------------------------------------------------------- PCD


def _pcd(rng, n=200):
    a = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                           ("ring", "<u2")])
    a["x"], a["y"], a["z"] = (rng.uniform(-20, 20, n) for _ in range(3))
    a["intensity"] = rng.integers(0, 3, n)  # repetitive columns make LZF back-references
    a["ring"] = rng.integers(0, 16, n)
    header = (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
              f"FIELDS x y z intensity ring\nSIZE 4 4 4 4 2\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
              f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n")
    return a, header


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_encodings(tmp_path, rng, encoding):
    a, header = _pcd(rng)
    f = tmp_path / "c.pcd"
    if encoding == "ascii":
        body = "\n".join(f"{r[0]!r} {r[1]!r} {r[2]!r} {r[3]!r} {r[4]}" for r in a.tolist())
        f.write_bytes((header + "DATA ascii\n" + body + "\n").encode())
    elif encoding == "binary":
        f.write_bytes((header + "DATA binary\n").encode() + a.tobytes())
    else:
        import lzf  # python-lzf: the C library PCL uses, to make an independent compressed file

        soa = b"".join(np.ascontiguousarray(a[name]).tobytes() for name in a.dtype.names)
        packed = lzf.compress(soa, len(soa) + 1024)
        f.write_bytes((header + "DATA binary_compressed\n").encode()
                      + struct.pack("<II", len(packed), len(soa)) + packed)
    pts = open_cloud(f).read()
    np.testing.assert_allclose(pts.x, a["x"], rtol=1e-6)
    np.testing.assert_allclose(pts.attrs["intensity"], a["intensity"], rtol=1e-6)
    np.testing.assert_array_equal(pts.attrs["ring"], a["ring"])


# ----------------------------------------------------------------------------- text


def test_csv_with_header_and_column_mapping(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("Easting,Northing,H,refl\n1.0,2.0,3.0,40\n4.0,5.0,6.0,41\n")
    reader = open_cloud(f, columns={"x": "Easting", "y": "Northing", "z": "H",
                                    "intensity": "refl"})
    assert reader.info().point_count == 2
    pts = reader.read()
    assert pts.x.tolist() == [1.0, 4.0] and pts.z.tolist() == [3.0, 6.0]
    assert pts.attrs["intensity"].tolist() == [40.0, 41.0]


def test_xyz_without_header_and_with_feet(tmp_path):
    f = tmp_path / "p.xyz"
    f.write_text("# comment\n10 20 30 7\n11 21 31 8\n")
    pts = open_cloud(f, units="ft").read()
    assert pts.x.tolist() == pytest.approx([3.048, 11 * 0.3048])
    assert pts.attrs["col3"].tolist() == [7.0, 8.0]


def test_text_mapping_to_missing_column(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match="no column for 'x'"):
        open_cloud(f).read()


# ----------------------------------------------------------------------------- E57


def test_e57_round_trip(tmp_path, rng):
    pye57 = pytest.importorskip("pye57")
    n = 1000
    data = {"cartesianX": rng.uniform(0, 10, n), "cartesianY": rng.uniform(0, 10, n),
            "cartesianZ": rng.uniform(0, 1, n), "intensity": rng.uniform(0, 1, n)}
    f = tmp_path / "scan.e57"
    with pye57.E57(str(f), mode="w") as e57:
        e57.write_scan_raw(data)
        e57.write_scan_raw(data)
    reader = open_cloud(f)
    assert reader.info().point_count == 2 * n
    pts = reader.read()
    np.testing.assert_allclose(pts.x[:n], data["cartesianX"])
    np.testing.assert_allclose(pts.attrs["intensity"][n:], data["intensity"])
    assert pts.attrs["point_source_id"].tolist() == [0] * n + [1] * n


# ----------------------------------------------------------------------------- bad input


def test_unknown_format(tmp_path):
    f = tmp_path / "cloud.xyzw"
    f.write_bytes(b"\x01\x02\x03")
    with pytest.raises(FormatError, match="unknown point-cloud format"):
        open_cloud(f)


def test_misnamed_binary_file(tmp_path):
    f = tmp_path / "cloud.laz"
    f.write_bytes(b"\x00" * 1000)
    with pytest.raises(FormatError, match="content is not LAS/LAZ"):
        open_cloud(f)


def test_truncated_las(tmp_path):
    f = tmp_path / "cut.las"
    _las("1.4", 6).write(f)
    f.write_bytes(f.read_bytes()[:-1000])
    with pytest.raises(FormatError, match="truncated"):
        open_cloud(f).read()


def test_corrupt_point_count_is_caught_before_allocation(tmp_path):
    f = tmp_path / "huge.las"
    _las("1.2", 3, extra=False).write(f)
    raw = bytearray(f.read_bytes())
    raw[107:111] = struct.pack("<I", 4_000_000_000)
    f.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match="truncated"):
        open_cloud(f).info()


def test_corrupt_laz_body(tmp_path):
    f = tmp_path / "bad.laz"
    _las("1.4", 6, n=20_000).write(f)
    raw = bytearray(f.read_bytes())
    start = len(raw) // 3
    raw[start:start + 20_000] = bytes(20_000)
    raw = raw[: len(raw) - len(raw) // 4]
    f.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match="truncated or corrupt|truncated"):
        open_cloud(f).read()


def test_empty_and_nan_clouds(tmp_path):
    empty = tmp_path / "empty.las"
    _las("1.2", 3, n=0, extra=False).write(empty)
    with pytest.raises(InputError, match="no points"):
        list(iter_points(open_cloud(empty)))
    f = tmp_path / "nan.xyz"
    f.write_text("1 2 3\nnan 2 3\n4 5 inf\n")
    with pytest.raises(InputError, match="2 point.s. have NaN or infinite .*first at index 1"):
        list(iter_points(open_cloud(f)))
    kept = list(iter_points(open_cloud(f), drop_invalid=True))
    assert sum(len(c) for c in kept) == 1


def _patched(src, dst, at, fmt, value):
    raw = bytearray(src.read_bytes())
    struct.pack_into(fmt, raw, at, value)
    dst.write_bytes(bytes(raw))
    return dst


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_damaged_header_fields_refused_at_once(tmp_path, suffix):
    import time

    f = tmp_path / f"good{suffix}"
    _las("1.4", 6, n=20_000).write(f)
    cases = [
        # the VLR count's top byte (byte 103): 2^24 records announced
        (100, "<I", 0x01000002, "VLRs announced"),
        # a header point count of 100 where the data holds 20,000
        (107, "<I", 100, "announces 100 points"),
        (247, "<Q", 100, "announces 100 points"),
        # an EVLR announced at an offset beyond the file
        (235, "<Q", 10**12, "EVLR at byte"),
        (243, "<I", 5, "EVLR"),
    ]
    for at, fmt, value, words in cases:
        bad = _patched(f, tmp_path / f"bad_{at}{suffix}", at, fmt, value)
        if at == 107:  # LAS 1.4 keeps the count twice: both damaged
            bad = _patched(bad, bad, 247, "<Q", 100)
        if at == 235:  # with one EVLR announced
            bad = _patched(bad, bad, 243, "<I", 1)
        t0 = time.perf_counter()
        with pytest.raises(FormatError, match=words):
            reader = open_cloud(bad)
            reader.info()
            list(iter_points(reader))
        assert time.perf_counter() - t0 < 2.0


def test_nan_heights_written_to_las_are_not_ground(tmp_path):
    las = _las("1.4", 6, n=1000)
    z = np.array(las.z)
    z[[5, 17]] = np.nan
    with np.errstate(invalid="ignore"):
        las.z = z  # what laspy writes for NaN: the integers' lowest value
    f = tmp_path / "nan.las"
    las.write(f)
    assert (laspy.read(f).Z == np.iinfo(np.int32).min).sum() == 2
    with pytest.raises(InputError, match="2 point\\(s\\) have NaN"):
        list(iter_points(open_cloud(f)))
    kept = np.concatenate([c.z for c in iter_points(open_cloud(f), drop_invalid=True)])
    assert len(kept) == 998 and kept.min() > -1.0


@pytest.mark.parametrize("content,words", [
    (b"", "the file is empty"), (b"\x00\x01\x02binary\x00", "binary content"),
    (b"t_m,z_m\nabc,def\n", "unreadable profile row"), (None, "is a folder")])
def test_profile_inputs_checked_by_kind(tmp_path, content, words):
    from roadmetry.io.profile import read_profile, read_transverse_csv

    f = tmp_path / "in.csv"
    if content is None:
        f.mkdir()
    else:
        f.write_bytes(content)
    for reader in (read_profile, read_transverse_csv):
        with pytest.raises(InputError, match=words) as err:
            reader(f)
        assert err.value.args[0].isascii() and "\n" not in err.value.args[0]
