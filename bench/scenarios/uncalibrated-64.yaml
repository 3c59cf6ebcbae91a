# 80 m of two-lane street driven twice (there and back) by a car-roof 64-laser sensor
# whose lasers are uncalibrated: elevation errors of 0.1 deg (std; up to about 0.25 deg)
# and range errors of 1.5 cm (std) per laser, the same on both passes. Ruts 4-15 mm.
name: uncalibrated-64
length_m: 80
alignment:
  - {straight: 40}
  - {arc: [40, 400]}
lanes_m: [-3.5, 0, 3.5]
vertical: [[0, 10], [80, 10.4]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.625, stations_m: [0, 80], depth_mm: [6, 15], width_m: 0.8}
  - {offset_m: -0.875, stations_m: [0, 80], depth_mm: [4, 10], width_m: 0.8}
  - {offset_m: 0.875, stations_m: [0, 80], depth_mm: [5, 8], width_m: 0.8}
  - {offset_m: 2.625, stations_m: [0, 80], depth_mm: [8, 12], width_m: 0.8}
roughness: {wheel_paths: [B, B, A, B], shared: 0.6}
roadside: {shoulder_m: 0.3, curb_mm: 150, sidewalk_m: 2}
survey: {sensor: vlp16, round_trips: 1, pose_error_m: 0.02, crs: "EPSG:28992"}
lidar: {beams: 64, elevation_error_deg: 0.1, range_error_m: 0.015, azimuth_step_deg: 0.35}
