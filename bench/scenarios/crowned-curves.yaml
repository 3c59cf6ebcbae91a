# 240 m of urban two-lane road built the older way: a parabolic crown (the chord to each
# edge at 2.5 %, 5 % at the edge), and two curves of 90 m radius entered by clothoids, so
# the cross section turns from the crown into 5 % of superelevation and back, each way;
# shallow ruts, four settlements, ISO 8608 class B and C wheel paths; mobile mapping.
name: crowned-curves
length_m: 240
alignment:
  - {straight: 30}
  - {clothoid: [30, 0, 0.0111]}
  - {arc: [30, 90]}
  - {clothoid: [30, 0.0111, 0]}
  - {straight: 20}
  - {clothoid: [30, 0, -0.0111]}
  - {arc: [20, -90]}
  - {clothoid: [30, -0.0111, 0]}
  - {straight: 20}
lanes_m: [-3.5, 0, 3.5]
vertical: [[0, 10], [120, 11.2, 80], [240, 10.4]]
cross_slope_pct: 2.5
crown_m: 0
crown_shape: parabolic
superelevation_pct: 5
design_radius_m: 90              # the runoff spans each clothoid
ruts:
  - {offset_m: -2.625, stations_m: [0, 240], depth_mm: [3, 8], width_m: 0.8}
  - {offset_m: -0.875, stations_m: [0, 240], depth_mm: [2, 5], width_m: 0.8}
  - {offset_m: 0.875, stations_m: [0, 240], depth_mm: [4, 6], width_m: 0.8}
  - {offset_m: 2.625, stations_m: [0, 240], depth_mm: [5, 3], width_m: 0.8}
depressions:
  - {station_m: 45, offset_m: -1.7, radius_m: 1.2, depth_mm: 22}
  - {station_m: 105, offset_m: 1.6, radius_m: 1.6, depth_mm: 30}
  - {station_m: 150, offset_m: -2.4, radius_m: 0.9, depth_mm: 18}
  - {station_m: 205, offset_m: 2.0, radius_m: 1.4, depth_mm: 25}
roughness: {wheel_paths: [B, C, B, B], shared: 0.6}
roadside: {shoulder_m: 0.3, curb_mm: 120, sidewalk_m: 2}
survey: {sensor: mms, spacing_m: 0.025, noise_mm: 3, round_trips: 1, crs: "EPSG:28992"}
