from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
AMSTERDAM = ROOT / "examples" / "amsterdam" / "road_ground_labelled_2293_9698.laz"
AMSTERDAM_PATH = ROOT / "examples" / "amsterdam" / "centreline_2293_9698.geojson"
AUTZEN = DATA / "autzen-als" / "autzen_trim.laz"
POTHOLE = DATA / "pothole-casts" / "model3_model_1.ply"
VLP16_PCD = DATA / "vlp16" / "1673400472138016708_decoded.pcd"


def postgres_url() -> str:
    """The test server's URL (ROADMETRY_TEST_POSTGRES), else skip (fail where
    ROADMETRY_REQUIRE_POSTGRES is set, as in CI)."""
    import os

    url = os.environ.get("ROADMETRY_TEST_POSTGRES")
    if url:
        return url
    if os.environ.get("ROADMETRY_REQUIRE_POSTGRES"):
        pytest.fail("a PostgreSQL server with PostGIS is required here: set "
                    "ROADMETRY_TEST_POSTGRES (.ci/run starts one)")
    pytest.skip("no PostgreSQL server given (ROADMETRY_TEST_POSTGRES; .ci/run starts one)")


def chromium() -> str:
    """The system's Chromium, else skip (fail where ROADMETRY_REQUIRE_BROWSER is set, as
    in CI)."""
    import os
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    if os.environ.get("ROADMETRY_REQUIRE_BROWSER"):
        pytest.fail("headless Chromium is required here (Debian: apt-get install chromium)")
    pytest.skip("no Chromium on this machine (.ci/run installs it)")


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(7)


def simulated_run(folder, sc, *, seed: int, run_args=()):
    """Simulate scenario ``sc`` into folder/sim and run `roadmetry run` on it into
    folder/run; returns (sim, run) folders."""
    from typer.testing import CliRunner

    from roadmetry.cli import app
    from roadmetry.simulate.run import write_survey

    sim = Path(folder) / "sim"
    sim.mkdir()
    write_survey(sc, sim, seed=seed)
    out = Path(folder) / "run"
    result = CliRunner().invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                      str(sim / "centreline.csv"), "-o", str(out),
                                      *run_args])
    assert result.exit_code == 0, result.output
    return sim, out
