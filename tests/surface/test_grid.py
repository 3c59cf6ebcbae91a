"""Surface grid: statistics against a brute-force computation, windows, passes, files."""

import numpy as np
import pytest

from roadmetry.export.grid import GridTiffWriter, read_grid_tiff, write_grid_csv
from roadmetry.road.windows import WindowStore
from roadmetry.surface.grid import Z_STATS, GridSpec, grid_points


def _points(rng, n=60_000, length=30.0, half=2.0):
    s = rng.uniform(0, length, n)
    t = rng.uniform(-half, half, n)
    z = 0.02 * t + 0.001 * s + rng.normal(0, 0.003, n)
    return s, t, z, rng.uniform(0, 100, n), rng.integers(0, 65535, (n, 3))


def _brute(s, t, z, attr, spec):
    out = {k: np.full((spec.n_s, spec.n_t), np.nan) for k in Z_STATS}
    out["count"] = np.zeros((spec.n_s, spec.n_t), dtype=int)
    out["intensity_mean"] = np.full((spec.n_s, spec.n_t), np.nan)
    for i in range(spec.n_s):
        for j in range(spec.n_t):
            s0 = spec.s0_m + i * spec.cell_s_m
            t0 = spec.t0_m + j * spec.cell_t_m
            m = (s >= s0) & (s < s0 + spec.cell_s_m) & (t >= t0) & (t < t0 + spec.cell_t_m)
            if m.any():
                v = z[m]
                out["count"][i, j] = m.sum()
                out["z_mean_m"][i, j] = v.mean()
                out["z_median_m"][i, j] = np.median(v)
                out["z_std_m"][i, j] = v.std()
                out["z_min_m"][i, j] = v.min()
                out["z_max_m"][i, j] = v.max()
                med = np.median(v)
                mad = np.median(np.abs(v - med))
                out["z_robust_m"][i, j] = v[np.abs(v - med) <= 5 * 1.4826 * mad].mean()
                out["intensity_mean"][i, j] = attr[m].mean()
    return out


def test_statistics_match_brute_force(rng):
    s, t, z, inten, rgb = _points(rng, n=20_000, length=6.0, half=0.5)
    spec = GridSpec.for_road(0.0, 6.0, 0.5, cell_s_m=1.0, cell_t_m=0.05)
    g = grid_points(s, t, z, spec=spec, intensity=inten, rgb=rgb)[0]
    ref = _brute(s, t, z, inten, spec)
    np.testing.assert_array_equal(g["count"], ref["count"])
    for name in Z_STATS[1:] + ("intensity_mean",):
        np.testing.assert_allclose(g[name], ref[name], rtol=1e-12, atol=1e-12, err_msg=name)
    assert g["red_mean"][0, 0] == pytest.approx(
        rgb[(s < 1) & (t < -0.45), 0].mean())


def test_empty_cells_are_nan_not_zero():
    spec = GridSpec.for_road(0.0, 3.0, 0.1, cell_s_m=1.0, cell_t_m=0.1)
    g = grid_points(np.array([0.5]), np.array([0.05]), np.array([0.0]), spec=spec)[0]
    assert g["count"].sum() == 1 and g["z_mean_m"][0, 1] == 0.0
    assert np.isnan(g["z_mean_m"]).sum() == spec.n_s * spec.n_t - 1
    assert np.isnan(g["z_median_m"][2]).all()


def test_even_count_median_is_the_mean_of_the_middle_two():
    spec = GridSpec.for_road(0.0, 1.0, 0.05, cell_s_m=1.0, cell_t_m=0.1)
    g = grid_points(np.full(4, 0.5), np.zeros(4), np.array([4.0, 1.0, 3.0, 2.0]), spec=spec)[0]
    assert g["z_median_m"][0, 0] == 2.5 and g["z_std_m"][0, 0] == pytest.approx(np.sqrt(1.25))


def test_robust_mean_leaves_out_what_stands_far_from_the_median():
    # heights 1..9 mm and one more: median 5.5 mm, MAD 2.5 mm, so the clip is 5 x 1.4826 x
    # 2.5 = 18.5 mm; a wheel's 60 mm point is left out, a 20 mm one (14.5 mm off) kept
    spec = GridSpec.for_road(0.0, 1.0, 0.05, cell_s_m=1.0, cell_t_m=0.1)
    for extra, expected in ((60.0, 5.0), (20.0, 65.0 / 10)):
        z = np.append(np.arange(1.0, 10.0), extra) / 1000
        g = grid_points(np.full(10, 0.5), np.zeros(10), z, spec=spec)[0]
        assert g["z_robust_m"][0, 0] == pytest.approx(expected / 1000, abs=1e-15)
        assert g["z_mean_m"][0, 0] == pytest.approx((45.0 + extra) / 10000, abs=1e-15)


def test_robust_mean_matches_brute_force_with_outliers(rng):
    # 5 % of the points 0.2-0.6 m up (wheels, kerb stones), cells of 1 to ~60 points
    s, t, z, inten, _ = _points(rng, n=6_000, length=4.0, half=0.5)
    z = np.where(rng.random(len(z)) < 0.05, z + rng.uniform(0.2, 0.6, len(z)), z)
    for cell_s in (1.0, 0.05):
        spec = GridSpec.for_road(0.0, 4.0, 0.5, cell_s_m=cell_s, cell_t_m=0.05)
        g = grid_points(s, t, z, spec=spec)[0]
        ref = _brute(s, t, z, inten, spec)
        np.testing.assert_allclose(g["z_robust_m"], ref["z_robust_m"], rtol=1e-12, atol=1e-12)
        if cell_s == 1.0:  # ~30 points a cell: the outliers are left out, the mean takes them
            assert np.nanmax(np.abs(g["z_robust_m"] - ref["z_median_m"])) < 0.005
            assert np.nanmax(g["z_mean_m"] - ref["z_median_m"]) > 0.03


def test_any_cell_size():
    spec = GridSpec.for_road(0.0, 10.0, 1.0, cell_s_m=0.25, cell_t_m=0.2)
    assert (spec.n_s, spec.n_t) == (41, 10)  # the end station itself is inside
    idx = spec.cell_index(np.array([0.3, 9.99, 10.0, 10.25]), np.array([-1.0, 0.99, 0.0, 0.0]))
    assert idx.tolist() == [1 * 10 + 0, 39 * 10 + 9, 40 * 10 + 5, -1]


def test_per_pass_groups(rng):
    s, t, z, _, _ = _points(rng, n=10_000, length=4.0, half=0.5)
    passes = rng.integers(0, 3, len(s))
    z = z + 0.01 * passes  # each pass 1 cm higher than the last
    spec = GridSpec.for_road(0.0, 4.0, 0.5, cell_s_m=1.0, cell_t_m=0.25)
    grids = grid_points(s, t, z, spec=spec, group=passes, n_groups=3)
    for k in range(3):
        m = passes == k
        alone = grid_points(s[m], t[m], z[m], spec=spec)[0]
        np.testing.assert_array_equal(grids[k]["count"], alone["count"])
        np.testing.assert_allclose(grids[k]["z_mean_m"], alone["z_mean_m"])
    diff = np.nanmean(grids[2]["z_mean_m"] - grids[0]["z_mean_m"])
    assert diff == pytest.approx(0.02, abs=1e-3)


def test_windows_spilled_to_disk_equal_one_block(rng, tmp_path):
    s, t, z, inten, rgb = _points(rng, n=50_000, length=40.0)
    spec = GridSpec.for_road(0.0, 40.0, 2.0, cell_s_m=1.0, cell_t_m=0.05)
    whole = grid_points(s, t, z, spec=spec, intensity=inten)[0]
    store = WindowStore(window_m=10.0, scratch=tmp_path / "w", memory_points=3_000)
    for part in np.array_split(np.arange(len(s)), 17):  # arrival in file order, small chunks
        store.add_points(s[part], t[part], z[part], intensity=inten[part])
    assert store.spilled > 40_000
    seen = 0
    for k, w in store.windows():
        wspec = spec.columns(10 * k, 10 * k + 10)
        g = grid_points(w["s"], w["t"], w["z"], spec=wspec, intensity=w["intensity"])[0]
        np.testing.assert_array_equal(g["count"], whole["count"][10 * k:10 * k + 10])
        np.testing.assert_allclose(g["z_median_m"], whole["z_median_m"][10 * k:10 * k + 10],
                                   atol=1e-6)  # t is kept as float32 in the window store
        seen += len(w["s"])
    assert seen == len(s) and not list((tmp_path / "w").glob("*.bin"))


def test_geotiff_round_trip_and_csv(rng, tmp_path):
    s, t, z, inten, _ = _points(rng, n=20_000, length=12.0, half=1.0)
    spec = GridSpec.for_road(0.0, 11.5, 1.0, cell_s_m=1.0, cell_t_m=0.05)
    g = grid_points(s, t, z, spec=spec, intensity=inten)[0]
    names = Z_STATS + ("intensity_mean",)
    f = tmp_path / "g.tif"
    with GridTiffWriter(f, spec, names) as w:
        w.write(SurfaceGridPart(g, 0, 5))
        w.write(SurfaceGridPart(g, 5, 12))
    back = read_grid_tiff(f)
    assert back.spec.n_s == 12 and back.spec.n_t == 40
    assert back.spec.t0_m == pytest.approx(-1.0) and back.spec.cell_t_m == pytest.approx(0.05)
    np.testing.assert_array_equal(back["count"], g["count"])
    np.testing.assert_allclose(back["z_mean_m"], g["z_mean_m"], rtol=1e-6)  # float32 bands
    import rasterio

    with rasterio.open(f) as ds:
        assert ds.descriptions[:2] == ("count", "z_mean_m")
        # Row 0 is the left edge t = +W: its centre is at t = W - dt/2.
        assert ds.xy(0, 0) == pytest.approx((0.5, 1.0 - 0.025))
    c = tmp_path / "g.csv"
    with open(c, "wb") as fh:
        rows = write_grid_csv(fh, g, names)
    table = np.loadtxt(c, delimiter=",")
    assert rows == (g["count"] > 0).sum() == len(table)
    first = table[0]
    i, j = int(first[0]), int(round((first[1] + 1.0) / 0.05 - 0.5))
    assert first[2] == g["count"][i, j] and first[3] == pytest.approx(g["z_mean_m"][i, j], abs=1e-6)


def SurfaceGridPart(grid, i0, i1):
    from roadmetry.surface.grid import SurfaceGrid

    return SurfaceGrid(grid.spec.columns(i0, i1), {k: v[i0:i1] for k, v in grid.stats.items()})


def test_csv_numbers_match_python_formatting(rng):
    from roadmetry.export.grid import format_table

    values = np.concatenate([rng.normal(0, 3, 2000), rng.uniform(-1e4, 1e4, 2000),
                             [0.0, -0.0, 0.5, 2.5, 1e-7, 123456.789]])
    for d in (0, 3, 6):
        text = format_table(values[:, None], [d]).decode().split()
        ours = np.array([float(x) for x in text])
        # within half a unit of the last decimal of the true value
        assert np.all(np.abs(ours - values) <= 0.5 * 10.0 ** -d * (1 + 1e-9) + 1e-9)
        python = [f"{v:.{d}f}" for v in values]
        agree = np.mean([a.lstrip("-") == b.lstrip("-") for a, b in zip(text, python)])
        assert agree > 0.999  # ties at the last digit may round either way
