# 80 m of unmarked residential street (6 m carriageway, no paint, 2.2 m parking strips with
# parked cars, 12 cm kerbs, sidewalks, building fronts) driven there and back by a car-roof
# 32-laser sensor whose lasers are uncalibrated: elevation errors 0.15 deg and range errors
# 2 cm (std) per laser, the same on both passes.
name: unmarked-32-uncalibrated
length_m: 80
alignment:                       # the curve entered by a clothoid, over which the
  - {straight: 30}               # crown turns into the curve's superelevation
  - {clothoid: [20, 0, 0.00333]}
  - {arc: [30, 300]}
design_radius_m: 300
lanes_m: [-3.0, 0, 3.0]
markings: false
vertical: [[0, 4], [80, 4.4]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.25, stations_m: [0, 80], depth_mm: [5, 10], width_m: 0.7}
  - {offset_m: -0.75, stations_m: [0, 80], depth_mm: [3, 7], width_m: 0.7}
  - {offset_m: 0.75, stations_m: [0, 80], depth_mm: [3, 6], width_m: 0.7}
  - {offset_m: 2.25, stations_m: [0, 80], depth_mm: [4, 8], width_m: 0.7}
roughness: {wheel_paths: [B, B, A, B], shared: 0.6}
roadside: {shoulder_m: 2.2, curb_mm: 120, sidewalk_m: 2}
clutter:
  obstacles:
    - {kind: vehicle, s_m: 12, t_m: 4.05, length_m: 4.5, width_m: 1.9, height_m: 1.5}
    - {kind: vehicle, s_m: 30, t_m: 4.0, length_m: 5.4, width_m: 1.95, height_m: 2.4}
    - {kind: vehicle, s_m: 55, t_m: 4.1, length_m: 4.2, width_m: 1.8, height_m: 1.5}
    - {kind: vehicle, s_m: 22, t_m: -4.05, length_m: 4.4, width_m: 1.85, height_m: 1.5}
    - {kind: vehicle, s_m: 63, t_m: -4.0, length_m: 4.6, width_m: 1.9, height_m: 1.6}
    - {kind: wall, s_m: 40, t_m: -9.5, length_m: 80, width_m: 0.4, height_m: 8}
    - {kind: wall, s_m: 40, t_m: 9.5, length_m: 80, width_m: 0.4, height_m: 8}
survey: {sensor: vlp16, round_trips: 1, pose_error_m: 0.02, crs: "EPSG:28992"}
lidar: {beams: 32, elevation_error_deg: 0.15, range_error_m: 0.02}
