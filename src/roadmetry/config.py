# SPDX-License-Identifier: BSD-3-Clause
"""One typed configuration, a section per stage.

Defaults are the published methods' values; each says where it comes from.
``roadmetry config dump`` prints them; every run writes its resolved copy beside
its outputs (``config.yaml``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class ReadConfig(_Section):
    """Reading point clouds."""

    crs: str | None = Field(None, description="CRS when the file has none, e.g. EPSG:7415")
    units: str | None = Field(None, description="horizontal unit override: m, mm, ft, us-ft")
    z_units: str | None = Field(None, description="vertical unit override")
    chunk_points: int = Field(2_000_000, gt=0, description="points per streamed chunk")
    drop_invalid: bool = Field(False, description="drop NaN/inf points instead of refusing")


class PathConfig(_Section):
    """Cleaning the trajectory (car-roof study, section III-B)."""

    min_pose_spacing_m: float = Field(1.5, gt=0, description="car-roof study: poses closer than "
                                      "1.5 m to the last kept one are dropped")
    reversal_angle_deg: float = Field(150.0, gt=90, le=180, description="heading change that "
                                      "marks a U-turn or reversal")
    turn_length_m: float = Field(30.0, gt=0, description="travel within which that change must "
                                 "happen")
    gap_distance_m: float = Field(10.0, gt=0, description="pose spacing reported as a gap")
    gap_time_s: float = Field(1.0, gt=0, description="pose interval reported as a gap")
    min_pass_length_m: float = Field(10.0, ge=0, description="shorter passes are dropped")
    reference_pass: int = Field(0, ge=0, description="pass whose path defines the road frame")


class CentrelineConfig(_Section):
    """Deriving a centreline from the points when no path is given."""

    cell_m: float = Field(1.0, gt=0, description="occupancy cell size")
    min_points_per_cell: int = Field(3, ge=1)
    step_m: float = Field(2.0, gt=0, description="spacing of the derived centreline's vertices")
    max_other_fraction: float = Field(0.1, ge=0, le=1, description="a second separate piece of "
                                      "road larger than this share makes the cloud ambiguous")


class FrameConfig(_Section):
    """The straightened road frame (car-roof study, eqs. 1-6)."""

    half_width_m: float = Field(10.0, gt=0, description="car-roof study eqs. 1-2: 10 m each "
                                "side of the path")
    node_spacing_m: float = Field(0.25, gt=0, description="path re-sampling step (0.16 mm chord "
                                  "error on a 50 m radius)")
    interpolation: Literal["auto", "spline", "linear"] = Field(
        "auto", description="auto: spline through trajectories, vertex to vertex on centrelines")
    lookup_cell_m: float = Field(0.5, gt=0, description="cell of the point-to-quad lookup")


class GridConfig(_Section):
    """The surface grid (car-roof study, section III-C: 1 m x 5 cm cells)."""

    cell_s_m: float = Field(1.0, gt=0, description="car-roof study: 1 m along the road")
    cell_t_m: float = Field(0.05, gt=0, description="car-roof study: 5 cm across")
    per_pass: bool = Field(False, description="also grid each pass apart")
    pass_source: Literal["auto", "point_source_id", "trajectory", "none"] = Field(
        "auto", description="where a point's pass comes from")


class RunConfig(_Section):
    """Processing by station windows."""

    window_m: float = Field(100.0, gt=0, description="station window; a multiple of cell_s_m")
    memory_points: int = Field(20_000_000, gt=0, description="points held in memory before the "
                               "windows spill to disk")
    threads: int | None = Field(None, gt=0, description="threads for the numba kernels")


class RoadmetryConfig(_Section):
    """The root of the configuration."""

    read: ReadConfig = ReadConfig()
    path: PathConfig = PathConfig()
    centreline: CentrelineConfig = CentrelineConfig()
    frame: FrameConfig = FrameConfig()
    grid: GridConfig = GridConfig()
    run: RunConfig = RunConfig()

    @model_validator(mode="after")
    def _window_fits_cells(self):
        ratio = self.run.window_m / self.grid.cell_s_m
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"run.window_m ({self.run.window_m}) must be a whole multiple of "
                             f"grid.cell_s_m ({self.grid.cell_s_m})")
        return self


def load_config(path=None, overrides: dict | None = None) -> RoadmetryConfig:
    """The defaults, updated from a YAML file and then from ``overrides`` (dotted keys)."""
    import yaml
    from pydantic import ValidationError

    from roadmetry.errors import ConfigError

    data: dict = {}
    if path is not None:
        try:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"{path}: cannot read the configuration ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: the configuration must be a mapping of sections")
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        section, _, name = key.partition(".")
        data.setdefault(section, {})[name] = value
    try:
        return RoadmetryConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "config"
        raise ConfigError(f"{where}: {err['msg']} (got {err.get('input')!r}); "
                          "see `roadmetry config dump` for the valid settings") from None


def dump_config(config: RoadmetryConfig) -> str:
    """The configuration as YAML."""
    import yaml

    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
