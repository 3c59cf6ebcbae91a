# 120 m of unmarked residential street: a 6 m carriageway (two-way, no paint), 2.2 m
# parking strips on both sides with parked cars, 120 mm kerbs, 2 m sidewalks; a gentle
# bend, shallow ruts, class B wheel paths; mobile mapping.
name: unmarked-residential
length_m: 120
alignment:
  - {straight: 50}
  - {arc: [70, 250]}
lanes_m: [-3.0, 0, 3.0]
markings: false
vertical: [[0, 4], [120, 4.6]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.25, stations_m: [0, 120], depth_mm: [3, 8], width_m: 0.7}
  - {offset_m: -0.75, stations_m: [0, 120], depth_mm: [2, 6], width_m: 0.7}
  - {offset_m: 0.75, stations_m: [0, 120], depth_mm: [2, 5], width_m: 0.7}
  - {offset_m: 2.25, stations_m: [0, 120], depth_mm: [4, 7], width_m: 0.7}
roughness: {wheel_paths: [B, B, B, B], shared: 0.6}
roadside: {shoulder_m: 2.2, curb_mm: 120, sidewalk_m: 2}
clutter:
  random: {parked_per_100m: 10, moving_per_pass: 0, pedestrians_per_100m: 2, debris: 0}
survey: {sensor: mms, spacing_m: 0.03, noise_mm: 3, round_trips: 1, crs: "EPSG:28992"}
