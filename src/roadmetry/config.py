# SPDX-License-Identifier: BSD-3-Clause
"""One typed configuration, a section per stage.

Defaults are the published methods' values; each says where it comes from.
``roadmetry config dump`` prints them; every run writes its resolved copy beside
its outputs (``config.yaml``).
"""

from __future__ import annotations

from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from roadmetry.errors import ConfigError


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
    min_cloud_coverage: float = Field(0.5, ge=0, le=1, description="share of the path's "
                                      "metres that must hold points; below it the path and "
                                      "the cloud are refused as not of one survey")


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
    cell_t_m: float = Field(0.05, gt=0, description="car-roof study: 5 cm across (2.5 cm "
                            "reads a narrow heave beside a deep rut better on a dense "
                            "multi-pass cloud, and a single-pass one noisier: "
                            "bench/RESULTS.md)")
    per_pass: bool | None = Field(None, description="also grid each pass apart; default: when "
                                  "the survey has two passes or more")
    pass_source: Literal["auto", "point_source_id", "trajectory", "none"] = Field(
        "auto", description="where a point's pass comes from")
    ring_calibration: bool = Field(True, description="where the points carry their laser "
                                   "(a ring attribute, two lasers or more), estimate each "
                                   "laser's height bias from the road and remove it before "
                                   "gridding (ring_calibration.csv)")
    ring_cell_m: tuple[float, float] = Field((0.5, 0.25), description="calibration cell, along "
                                             "and across the road (m), each > 0")

    @field_validator("ring_cell_m")
    @classmethod
    def _positive_cell(cls, v):
        if not all(x > 0 for x in v):
            raise ValueError("both sides of the calibration cell must be > 0 m")
        return v


class AlignConfig(_Section):
    """Pass-to-pass alignment on the road surface (several passes only)."""

    enabled: bool = Field(True, description="align the passes to one another before they are "
                          "combined (lateral shift, height, roll per window)")
    window_m: float = Field(20.0, gt=0, description="station window of one match (windows "
                            "overlap by half)")
    max_shift_m: float = Field(0.3, gt=0, description="largest lateral shift searched")
    outlier_m: float = Field(0.05, gt=0, description="combining the aligned passes, a pass this "
                             "far from the others' median in a cell (a vehicle one pass saw) "
                             "is left out there")


class LanesConfig(_Section):
    """Lane markings, curbs and lanes (drone study: lanes between the white lines)."""

    fixed_edges_m: list[float] | None = Field(None, description="lane edges right to left, "
                                              "m, where a road has no markings")
    min_contrast: float = Field(0.8, gt=0, description="marking cells: brightness at least "
                                "1 + this times the pavement's beside them")
    window_m: float = Field(2.0, gt=0, description="width of the pavement compared with")
    max_width_m: float = Field(0.4, gt=0, description="widest run of bright cells taken as "
                               "one marking (markings are 0.10-0.30 m)")
    curb_step_m: float = Field(0.08, gt=0, description="height step marking a curb")
    knot_m: float = Field(20.0, gt=0, description="knot spacing of a marking's fitted t(s)")
    min_length_m: float = Field(15.0, ge=0, description="shorter marking tracks are dropped")
    wheel_paths: tuple[float, float] = Field((0.25, 0.75), description="drone study: wheel "
                                             "paths at 1/4 and 3/4 of the lane width")


class ProfilesConfig(_Section):
    """Transverse and longitudinal profiles, rut depth and IRI."""

    rut_method: Literal["wire", "straightedge", "r48", "mlit"] = Field(
        "wire", description="rut depth method (the index library's)")
    straightedge_m: float = Field(1.8, gt=0, description="straightedge length")
    smooth_m: float = Field(0.15, ge=0, description="half-width of the robust local quadratic "
                            "that smooths a section's transverse profile before the rut "
                            "method (0: none)")
    smooth_noise_mm: float = Field(0.4, ge=0, description="a transverse profile whose "
                                   "noise (the robust scale of what that smoothing takes "
                                   "out, over the share of white noise it leaves there) is "
                                   "below this is not smoothed: such noise lifts the wire "
                                   "less than the smoothing lowers a narrow crest (a heave "
                                   "beside a rut reads up to 2 mm shallow); 0: always smoothed")
    station_noise_mm: float = Field(0.2, ge=0, description="a section's rut is the mean of its "
                                    "stations' where their profiles are this quiet (the "
                                    "median robust scale of what their smoothing takes out, "
                                    "mm), else that of the section's median profile: the "
                                    "noise left would lift each station's wire")
    cell_height: Literal["robust_mean", "median"] = Field(
        "robust_mean", description="the height of a cell the profiles take (the transverse "
        "ones of the 1 m cells, the longitudinal ones of the fine cells): the mean of its "
        "heights within 5 robust standard deviations of their median (robust_mean; a "
        "longitudinal sample then takes its band's cells likewise, weighted by their "
        "points), or their median (and a sample its band's median)")
    edge_band_m: float = Field(0.075, ge=0, description="cells this close to a lane edge (the "
                               "inner half of its marking) keep their mean height, unsmoothed")
    longitudinal_dx_m: float = Field(0.125, gt=0, description="longitudinal profiles (and "
                                     "the fine grid's cells along the road) every 12.5 cm: "
                                     "the drone study's 25 cm cells average the profile over "
                                     "25 cm and read the IRI about 2 % low even with their "
                                     "point values; the IRI's own 250 mm moving average "
                                     "then applies")
    footprint_m: float = Field(0.10, gt=0, le=0.5, description="width across the wheel "
                               "path's line of the profiler's footprint: a longitudinal "
                               "sample takes the cells within half of it, weighted by a tent "
                               "(a band wider than a profiler's mixes in the neighbouring "
                               "surface and reads the IRI low where the wheel paths differ)")
    noise_band_m: float = Field(0.15, gt=0, description="half-width across the line of the "
                                "cells whose third differences across measure the noise of "
                                "the longitudinal samples beside the line")
    noise_estimate: Literal["passes", "beside"] = Field(
        "passes", description="how the noise of the longitudinal profiles is measured: "
        "passes (where two or more aligned passes see the wheel path: from each pass's "
        "own profile's departure from the combined one, which holds the passes' pose and "
        "mapping errors as well as their points' noise; beside the line with one pass) "
        "or beside (always by the third differences across of the cells beside the line, "
        "which see only the points' noise)")
    iri_noise_correction: Literal["auto", "on", "off"] = Field(
        "auto", description="take the noise's own IRI out of the IRI in quadrature: on, "
        "off, or auto (wherever it was measured from the passes; measured beside the line, "
        "where it is iri_noise_share of the profile's or more: on the mobile-mapping "
        "preset, its noise 10-24 % of the IRI, taking it out read the IRI 2 % under the "
        "truth, on the drone presets, 28 % and more, it took a bias of +4 % to -0.5 %)")
    iri_noise_share: float = Field(0.25, ge=0, le=1, description="auto, noise measured "
                                   "beside the line: the noise's share of a profile's IRI "
                                   "from which it is taken out")

    @field_validator("iri_noise_correction", mode="before")
    @classmethod
    def _on_off(cls, v):
        return {True: "on", False: "off"}.get(v, v) if isinstance(v, bool) else v


class ReferenceConfig(_Section):
    """The reference surface the deviation (depth) is measured from."""

    method: Literal["road", "plane", "quadric"] = Field(
        "road", description="road: follows the road per lane and window (default; the SfM "
        "study found planes fail on long sloped sections); plane: RANSAC (drone study); "
        "quadric: 2.5D quadric (SfM study), each per section of window_m")
    window_m: float = Field(10.0, gt=0, description="station window of one fit (windows "
                            "overlap by half)")
    across: Literal["plane", "quadratic"] = Field(
        "quadratic", description="road: the fit's shape across each lane: quadratic (curved "
        "across, as crowned and worn lanes are, with a cross slope that may turn along the "
        "window) or plane (straight across)")
    ransac_distance_m: float = Field(0.02, gt=0, description="RANSAC inlier distance")
    exclude_mm: float = Field(5.0, ge=0, description="road: a second fit leaves out the "
                              "local depressions the first one found deeper than this "
                              "(deviation averaged over 1 m), so a settlement metres "
                              "across does not drag the reference into it; 0: one fit")


class DeformationConfig(_Section):
    """Deformation regions (drone study: DBSCAN on x, y and weighted elevation)."""

    threshold_mm: float = Field(10.0, gt=0, description="cells deviating more are deformed")
    eps_m: float = Field(0.15, gt=0, description="DBSCAN neighbourhood radius")
    min_samples: int = Field(4, ge=1, description="DBSCAN core point neighbours (itself "
                             "included)")
    min_area_m2: float = Field(0.25, ge=0, description="smaller regions are dropped, unless "
                               "25 mm deep or more (a pothole)")
    rut_window_m: float = Field(20.0, gt=0, description="running median along the road that "
                                "separates ruts (along the road) from local deformation")
    depth_window_m: float = Field(0.25, gt=0, description="a region's maximum depth is the "
                                  "deepest median of its cells over squares this wide (a "
                                  "measuring foot; the deepest single cell is its deepest "
                                  "noise)")


class SectionsConfig(_Section):
    """Sections per lane."""

    @field_validator("lengths_m")
    @classmethod
    def _positive(cls, v):
        if any(x <= 0 for x in v):
            raise ValueError("every section length must be > 0 m")
        return v

    lengths_m: list[float] = Field([10.0, 100.0], min_length=1,
                                   description="section lengths, each > 0")
    min_points_per_m2: float = Field(100.0, ge=0, description="flag low point density below")
    max_pass_spread_mm: float = Field(3.0, ge=0, description="flag rut depths whose passes "
                                      "disagree by more (standard deviation)")
    max_gap_pct: float = Field(5.0, ge=0, le=100, description="flag gaps: a section whose "
                               "fine stations (between its first and last with a height) "
                               "have none across the lane in more than this share")
    object_height_m: float = Field(0.05, gt=0, description="cells standing this far above "
                                   "the reference are an object on the road (a vehicle, "
                                   "debris); the pavement itself never does: heave and raised "
                                   "patches stay under 3 cm")


class ReportConfig(_Section):
    """What ``roadmetry run`` writes for the map and the reader."""

    geopackage: bool = Field(True, description="survey.gpkg and the map rasters (height, "
                             "deviation, density in the survey's CRS)")
    html: bool = Field(True, description="report.html (self-contained) and figures/*.png")
    map_cell_m: float = Field(0.25, gt=0, description="cell of the rasters resampled into "
                              "the survey's CRS")


class MappingConfig(_Section):
    """``roadmetry map``: raw scans to a map (car-roof study: NDT mapping; here KISS-ICP)."""

    max_range_m: float = Field(100.0, gt=0, description="points farther from the sensor are "
                               "dropped (VLP-16: 100 m)")
    min_range_m: float = Field(1.5, ge=0, description="points nearer are dropped (the car "
                               "itself)")
    voxel_m: float | None = Field(None, gt=0, description="KISS-ICP voxel; default: "
                                  "max_range_m / 100, as KISS-ICP does")
    deskew: bool = Field(True, description="undo the motion within a revolution (constant "
                         "velocity, per-point times)")
    start_m: float = Field(10.0, ge=0, description="with GNSS: the first scans, over this "
                           "distance, are placed by the GNSS track before the odometry takes "
                           "over (a sparse scanner's first scans slide otherwise)")
    georef_window_m: float = Field(20.0, gt=0, description="with GNSS: track length of each "
                                   "similarity fit of the odometry to the GNSS track")
    georef_step_m: float = Field(5.0, gt=0, description="with GNSS: spacing of those fits, "
                                 "interpolated between (slow odometry drift removed)")
    track_slide_m: float = Field(0.05, ge=0, description="with GNSS: a scan whose "
                                 "registered step departs from the track's along the track "
                                 "by more than this (plus track_slide_share of the step) is "
                                 "moved along the track by it (scan matching slides along an "
                                 "open road)")
    track_slide_share: float = Field(0.1, ge=0, description="with GNSS: that tolerance's "
                                     "share of the track's step between scans")
    gnss_smooth_s: float = Field(0.3, ge=0, description="with GNSS: each scan's position "
                                 "follows the track, its residual smoothed over this time "
                                 "(Gaussian sigma; 0: windows only)")
    gnss_time_offset_s: float = Field(0.0, description="added to the GNSS track's times to "
                                      "bring them into the scans' time base")
    refine_rounds: int = Field(3, ge=0, description="rounds of the per-scan height, roll "
                               "and pitch refinement against the pass's own ground (0: off)")
    refine_range_m: float = Field(20.0, gt=0, description="ground points this near their "
                                  "sensor take part in that refinement")
    refine_cell_m: float = Field(0.5, gt=0, description="cell of the consensus ground")
    align_passes: bool = Field(True, description="align every pass to the first on the static "
                               "scene (ICP) before they are combined")
    min_speed_m_s: float = Field(0.5, ge=0, description="a recording slower than this over its "
                                 "whole length has no motion to map")
    slow_speed_m_s: float = Field(2.0, ge=0, description="without GNSS: a recording slower "
                                  "than this over its whole length is mapped with a warning "
                                  "(scan matching may have slid along an open road)")
    imu: bool = Field(True, description="use the IMU where there is one (--imu or the bag's "
                      "sensor_msgs/Imu): its rates predict each scan's turn, its gravity "
                      "levels the odometry's roll and pitch")
    imu_rotation_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="the IMU's axes in the LiDAR's: roll, pitch, yaw (deg; "
        "applied yaw, then pitch, then roll), the lidar-IMU extrinsic rotation")
    imu_time_offset_s: float = Field(0.0, description="added to the IMU's times to bring "
                                     "them into the scans' time base")
    gravity_window_s: float = Field(5.0, gt=0, description="the IMU's gravity at a scan is "
                                    "the mean of its specific force over this time (Gaussian "
                                    "sigma, s), carried by its rates")


class GroundConfig(_Section):
    """Ground filtering of the mapped scans (car-roof study: ground filter, then Fig. 7(d)'s
    objects left on the road removed)."""

    method: Literal["ray", "csf"] = Field("ray", description="ray: per scan along each laser "
                                          "azimuth, as Autoware's ray ground filter; csf: the "
                                          "cloth simulation filter on the mapped pass")
    sensor_height_m: float | None = Field(None, gt=0, description="sensor above the road; "
                                          "default: measured from the scans")
    sector_deg: float = Field(0.4, gt=0, description="ray: azimuth width of one ray")
    local_slope_deg: float = Field(8.0, gt=0, description="ray: steepest step between "
                                   "neighbouring points still on the ground")
    general_slope_deg: float = Field(5.0, gt=0, description="ray: steepest line from under "
                                     "the sensor to a ground point")
    step_m: float = Field(0.08, gt=0, description="ray: height step that starts an object "
                          "(a curb is 0.1-0.15 m)")
    foot_m: float = Field(0.2, ge=0, description="ray: ground points this close before such "
                          "a step are the object's foot")
    cloth_resolution_m: float = Field(0.5, gt=0, description="csf: cloth grid")
    class_threshold_m: float = Field(0.2, gt=0, description="csf: distance to the cloth still "
                                     "ground")
    rigidness: int = Field(3, ge=1, le=3, description="csf: 1 steep terrain .. 3 flat")
    object_height_m: float = Field(0.1, gt=0, description="after filtering, points standing "
                                   "this far above the local road surface (in the road frame) "
                                   "are removed")
    surface_cell_m: float = Field(0.5, gt=0, description="cell of that local road surface")


class RunConfig(_Section):
    """Processing by station windows."""

    window_m: float = Field(100.0, gt=0, description="station window; a multiple of cell_s_m")
    memory_points: int = Field(20_000_000, gt=0, description="points held in memory before the "
                               "windows spill to disk")
    threads: int | None = Field(None, gt=0, description="threads for the numba kernels")
    workers: int | None = Field(None, gt=0, description="run the station windows (and a "
                                "network's surveys) as Dask tasks on a local cluster of this "
                                "many worker processes (pip install 'roadmetry[dask]')")
    scheduler: str | None = Field(None, description="an existing Dask scheduler, "
                                  "tcp://HOST:PORT (default: DASK_SCHEDULER_ADDRESS / Dask's "
                                  "scheduler-address setting)")
    scratch: str | None = Field(None, description="on a cluster: where the windows go for "
                                "the workers: a folder every worker reads (a shared "
                                "filesystem) or an fsspec URL (s3://bucket/scratch, each "
                                "window copied there); default: the output's temporary "
                                "folder")
    point_deviation: bool = Field(False, description="run: also write points.laz, every "
                                  "point in the frame with station_m, offset_m and its "
                                  "deviation_m from the reference (one more pass over the "
                                  "cloud)")


class PhotoConfig(_Section):
    """``roadmetry photo``: drone images to a dense cloud (plane-sweep stereo and fusion)."""

    estimator: Literal["plane-sweep"] = Field("plane-sweep", description="depth estimator "
                                              "(roadmetry.photo.mvs.ESTIMATORS)")
    device: Literal["cpu", "cuda"] = Field("cpu", description="where the sweep runs: cpu "
                                           "(numba, unless backend is torch) or cuda (torch)")
    backend: Literal["numba", "torch"] | None = Field(None, description="the sweep's "
                                                      "backend; default: numba on the cpu, "
                                                      "torch on cuda")
    resolution_m: float = Field(0.015, gt=0, description="fused cloud: one point per cell of "
                                "this size in plan (the drone study's cloud is about 1.5 cm)")
    orthophoto: bool = Field(True, description="write orthophoto.tif, a true orthophoto of "
                             "the pavement (roadmetry.photo.ortho)")
    ortho_gsd_m: float | None = Field(None, gt=0, description="the orthophoto's pixel; "
                                      "default: the images' median ground sampling distance")
    ortho_cell_m: float = Field(0.03, gt=0, description="the orthophoto's surface model: the "
                                "fused cloud's mean height per cell of this size (empty cells "
                                "take their nearest neighbour's within 3 cells)")
    height_m: float = Field(15.0, gt=0, description="flight height above the pavement, for "
                            "the first guess of the pavement's level when no ground control "
                            "lies under an image (drone study: 15 m)")
    band_m: float = Field(0.06, gt=0, description="the sweep spans +-band_m around the "
                          "pavement's level from the coarse sweep (what the pavement does "
                          "within half a metre: ruts, a settlement's wall, the crown)")
    planes: int = Field(64, ge=3, description="surfaces swept across the band")
    guide: int = Field(2, ge=1, le=4, description="2: the band is first swept on the images "
                       "shrunk twice each way (half the surfaces), and the full-size sweep "
                       "spans only +-guide_band_m around those heights at the same step "
                       "(17 surfaces instead of 64: 2.2x faster, the same accuracy on "
                       "rendered surveys); 1: the whole band at full size")
    guide_band_m: float = Field(0.015, gt=0, description="with guide > 1: the full-size "
                                "sweep's band around the guiding heights")
    depth_scale: int = Field(1, ge=1, le=8, description="depth maps on the images shrunk "
                             "this many times each way (block means; window and aggregate "
                             "stay in its pixels): 2 makes them about 4x faster with a depth "
                             "pixel of twice the GSD, still finer than a 1.5 cm cloud at 5 mm "
                             "GSD (MVSNet's depth maps are a quarter of its images' size)")
    window: int = Field(7, ge=3, description="NCC window, pixels (odd)")
    aggregate: int = Field(9, ge=1, description="cost aggregation window, pixels (odd; "
                           "measured on rendered surveys: 9 brings 2.2 mm per pixel to 1.7)")
    neighbours: int = Field(4, ge=1, description="neighbour images per depth map")
    best_of: int = Field(2, ge=1, description="the best this many neighbours' costs are "
                         "averaged (a vehicle in one view does not spoil the others)")
    min_overlap: float = Field(0.3, gt=0, lt=1, description="a neighbour's footprint must "
                               "overlap the image's by this share")
    min_confidence: float = Field(0.5, ge=-1, le=1, description="NCC below which a pixel's "
                                  "height is rejected")
    min_texture: float = Field(3.0, ge=0, description="grey-level standard deviation over "
                               "the NCC window below which a pixel is not matched (uniform "
                               "paint matches anywhere)")
    tolerance_m: float = Field(0.01, gt=0, description="fusion: heights of other views "
                               "within this agree")
    min_views: int = Field(2, ge=1, description="fusion: a pixel's point needs this many "
                           "agreeing other views (all of them where fewer see it)")
    focal_px: float | None = Field(None, gt=0, description="SfM: a calibrated focal length "
                                   "(pixels), held fixed (reduces the bowl of parallel nadir "
                                   "strips); default: the EXIF's, held fixed too")
    refine_focal: bool = Field(False, description="SfM: refine the focal length (and a radial "
                               "distortion) in the bundle adjustment, from the EXIF's or the "
                               "image size; only with oblique strips")
    gcp_bundle: bool = Field(True, description="SfM with three or more ground control "
                             "points seen in two images each: after the similarity onto "
                             "them, a bundle adjustment with the GCPs held fixed (a "
                             "similarity moves the model as a whole; the fixed points also "
                             "hold it where it has drifted out of shape between them)")
    detect_targets: bool = Field(True, description="SfM with --gcp and no "
                                 "gcp_observations.csv: find the quartered targets in the "
                                 "images (told apart by the image GPS)")
    target_size_m: float = Field(0.5, gt=0, description="side of the painted quartered "
                                 "targets (ground control), m")
    target_search_m: float = Field(2.0, gt=0, description="targets are looked for within "
                                   "this of where the GPS-placed model puts them, m")
    max_exhaustive: int = Field(50, ge=2, description="SfM: up to this many images are "
                                "matched exhaustively; more: sequential + GPS-spatial pairs")
    detector_classes: list[str] = Field(
        ["car", "truck", "bus", "motorcycle", "bicycle", "vehicle"],
        description="--detector yolo:MODEL.pt: the model's classes to mask (COCO's road "
        "vehicles, and the one class of roadmetry train-detector)")
    detector_confidence: float = Field(0.25, gt=0, lt=1, description="--detector: boxes "
                                       "below this confidence are not masked")
    detector_margin_px: int = Field(8, ge=0, description="--detector: each box "
                                    "grown by this many pixels each side (the vehicle's edge, "
                                    "blur)")
    detector_imgsz: int | None = Field(None, ge=32, description="--detector: the image size "
                                       "the model runs at (pixels, long side); default: the "
                                       "size it was trained at (640 if it does not say)")


class MapConfig(_Section):
    """``roadmetry serve``: the web map's class breaks and tiles. A measure's classes
    follow the report's four condition classes where the MCI defines them (the MCI's own
    thresholds; the rut depth at which MCI2, the rut form, reaches them); the others are
    stated assumptions, kept here as settings."""

    mci_breaks: list[float] = Field([3.0, 4.0, 5.0], description="MCI: repair urgently "
                                    "/ repair / watch / good (roadmetry.measures.mci)")
    rut_breaks_mm: list[float] | None = Field(None, description="rut depth classes, mm; "
                                              "default: where MCI2 = 10 - 0.54 D^0.7 "
                                              "reaches 5, 4 and 3 (24.0, 31.2, 38.9 mm)")
    iri_breaks_m_per_km: list[float] = Field(
        [1.50, 2.68], description="IRI and MRI classes, m/km: good / fair / poor at 95 and "
        "170 in/mi (the US federal pavement performance measure, 23 CFR 490.313; an "
        "assumption for other networks)")
    distress_breaks_pct: list[float] = Field([5.0, 15.0, 30.0], description="distress level "
                                             "and deformation area classes, % (assumption)")
    rut_rate_breaks_mm_per_year: list[float] = Field([1.0, 2.0, 4.0], description="rut "
                                                     "depth growth classes (assumption)")
    iri_rate_breaks_m_per_km_per_year: list[float] = Field(
        [0.05, 0.1, 0.2], description="MRI growth classes (assumption)")
    outline_zoom: int = Field(16, ge=0, le=24, description="from this zoom on, sections are "
                              "drawn as their outlines; below it, as lines of lanes")
    overview_px: float = Field(6.0, gt=0, description="below outline_zoom, consecutive "
                               "sections are merged into lines at least this many pixels "
                               "long, each with its sections' worst values")


class CracksConfig(_Section):
    """``roadmetry cracks``: crack maps of pavement images and the cracking ratio."""

    method: Literal["unet", "ridge"] = Field("unet", description="the shipped U-Net, or "
                                             "the classical line detector (no torch)")
    weights: str | None = Field(None, description="the U-Net's weights (crack_unet.pt of "
                                "`roadmetry train-cracks`); default: the shipped ones")
    threshold: float = Field(0.5, gt=0, lt=1, description="crack probability from which a "
                             "pixel is a crack (U-Net)")
    max_gsd_m: float = Field(0.002, gt=0, description="the coarsest pixel the cracks are "
                             "measured at; coarser imagery is refused (a crack narrower "
                             "than about a pixel does not show, and the shipped model, "
                             "trained at 2 mm, reads 3.5 mm imagery with a pixel F1 of "
                             "0.36: bench/RESULTS.md)")
    cell_m: float = Field(0.5, gt=0, description="mesh cell of the cracking ratio "
                          "(practice, an assumption: ../standards)")
    one_crack_share: float = Field(0.6, ge=0, le=1, description="the share of a cell with "
                                   "one crack counted cracked (assumption)")
    more_cracks_share: float = Field(1.0, ge=0, le=1, description="the share of a cell "
                                     "with two or more cracks (assumption)")
    min_branch_m: float = Field(0.05, gt=0, description="a crack counts in a cell where "
                                "this much of it lies inside")
    min_length_m: float = Field(0.03, gt=0, description="detected pieces shorter than this "
                                "are dropped")
    joint_length_m: float = Field(1.0, gt=0, description="straight pieces of detected line "
                                  "that line up over this much or more are a sawn joint, "
                                  "not a crack, and are dropped (an assumption: cracks "
                                  "wander)")
    joint_straightness_m: float = Field(0.003, ge=0, description="... each and all of them "
                                        "within this of their line (0: no line dropped)")
    measure: bool = Field(True, description="`roadmetry run` measures the cracks where the "
                          "points are dense enough (their spacing at most max_gsd_m) and "
                          "carry intensity or colour")
    tile_m: float = Field(10.0, gt=0, description="`run` images the lanes in tiles this long "
                          "(a multiple of cell_m)")
    max_height_m: float = Field(0.05, gt=0, description="`run` images the points within this "
                                "of their 1 m cell's median height (the pavement: not a "
                                "vehicle, a kerb's top, a wall)")


class RoadmetryConfig(_Section):
    """The root of the configuration."""

    read: ReadConfig = ReadConfig()
    path: PathConfig = PathConfig()
    centreline: CentrelineConfig = CentrelineConfig()
    frame: FrameConfig = FrameConfig()
    grid: GridConfig = GridConfig()
    align: AlignConfig = AlignConfig()
    lanes: LanesConfig = LanesConfig()
    profiles: ProfilesConfig = ProfilesConfig()
    reference: ReferenceConfig = ReferenceConfig()
    deformation: DeformationConfig = DeformationConfig()
    sections: SectionsConfig = SectionsConfig()
    report: ReportConfig = ReportConfig()
    mapping: MappingConfig = MappingConfig()
    ground: GroundConfig = GroundConfig()
    photo: PhotoConfig = PhotoConfig()
    run: RunConfig = RunConfig()
    map: MapConfig = MapConfig()
    cracks: CracksConfig = CracksConfig()

    @model_validator(mode="after")
    def _window_fits_cells(self):
        ratio = self.run.window_m / self.grid.cell_s_m
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"run.window_m ({self.run.window_m}) must be a whole multiple of "
                             f"grid.cell_s_m ({self.grid.cell_s_m})")
        tiles = self.cracks.tile_m / self.cracks.cell_m
        if abs(tiles - round(tiles)) > 1e-6 or round(tiles) < 1:
            raise ValueError(f"cracks.tile_m ({self.cracks.tile_m}) must be a whole multiple "
                             f"of cracks.cell_m ({self.cracks.cell_m})")
        return self


def load_config(path=None, overrides: dict | None = None) -> RoadmetryConfig:
    """The defaults, updated from a YAML file and then from ``overrides`` (dotted keys)."""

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
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
