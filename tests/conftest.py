from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
AMSTERDAM = ROOT / "examples" / "amsterdam" / "road_ground_labelled_2293_9698.laz"
AMSTERDAM_PATH = ROOT / "examples" / "amsterdam" / "centreline_2293_9698.geojson"
AUTZEN = DATA / "autzen-als" / "autzen_trim.laz"
POTHOLE = DATA / "pothole-casts" / "model3_model_1.ply"
VLP16_PCD = DATA / "vlp16" / "1673400472138016708_decoded.pcd"


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(7)
