# Set-up and the two everyday jobs. `make demo` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
DEMO_CLOUD = examples/amsterdam/road_ground_labelled_2293_9698.laz
DEMO_PATH  = examples/amsterdam/centreline_2293_9698.geojson

.PHONY: demo test bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $@

demo: $(BIN)/.installed
	$(BIN)/roadmetry run $(DEMO_CLOUD) --path $(DEMO_PATH) --crs EPSG:7415 -o out/demo --overwrite
	@echo "outputs in out/demo/: grid.tif (road-frame GeoTIFF), grid.csv, path.csv, summary.json, config.yaml"

test: $(BIN)/.installed
	$(BIN)/python -m pytest

bench: $(BIN)/.installed
	$(BIN)/python bench/bench_frame_grid.py all

clean:
	rm -rf out bench/out bench/data .pytest_cache
