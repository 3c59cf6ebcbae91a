# Set-up and the two everyday jobs. `make demo` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin

.PHONY: demo test bench clean maplibre

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $@

demo: $(BIN)/.installed
	$(BIN)/roadmetry simulate demo -o out/sim --overwrite
	$(BIN)/roadmetry run out/sim/cloud.laz --path out/sim/centreline.csv -o out/demo --overwrite
	@echo "outputs in out/demo/ (report.html, survey.gpkg, sections.csv, profiles, rasters, deformation regions, ...); the survey and its truth in out/sim/"

test: $(BIN)/.installed
	$(BIN)/python -m pytest

bench: $(BIN)/.installed
	$(BIN)/python bench/bench_frame_grid.py all

clean:
	rm -rf out bench/out bench/data .pytest_cache

# MapLibre GL JS for the web map (`roadmetry serve`), from npm into the package
maplibre:
	cd web && npm install --no-audit --no-fund
	cp web/node_modules/maplibre-gl/dist/maplibre-gl.mjs \
	   web/node_modules/maplibre-gl/dist/maplibre-gl-worker.mjs \
	   web/node_modules/maplibre-gl/dist/maplibre-gl.css \
	   web/node_modules/maplibre-gl/LICENSE.txt src/roadmetry/serve/static/maplibre/
