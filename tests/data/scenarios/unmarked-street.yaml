# 60 m of unmarked residential street: a 6 m carriageway (no paint), 2.2 m parking strips
# with parked cars, 120 mm kerbs at +-5.2 m, 2 m sidewalks; shallow ruts; mobile mapping.
name: unmarked-street
length_m: 60
alignment:
  - {straight: 30}
  - {arc: [30, 250]}
lanes_m: [-3.0, 0, 3.0]
markings: false
vertical: [[0, 4], [60, 4.3]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.25, stations_m: [0, 60], depth_mm: [4, 8], width_m: 0.7}
  - {offset_m: -0.75, stations_m: [0, 60], depth_mm: [3, 6], width_m: 0.7}
  - {offset_m: 0.75, stations_m: [0, 60], depth_mm: [3, 5], width_m: 0.7}
  - {offset_m: 2.25, stations_m: [0, 60], depth_mm: [5, 7], width_m: 0.7}
roughness: A
roadside: {shoulder_m: 2.2, curb_mm: 120, sidewalk_m: 2}
clutter:
  obstacles:
    - {kind: vehicle, s_m: 12, t_m: 4.05, length_m: 4.5, width_m: 1.9, height_m: 1.5}
    - {kind: vehicle, s_m: 24, t_m: 4.0, length_m: 5.4, width_m: 1.95, height_m: 2.4}
    - {kind: vehicle, s_m: 40, t_m: 4.1, length_m: 4.2, width_m: 1.8, height_m: 1.5}
    - {kind: vehicle, s_m: 20, t_m: -4.05, length_m: 4.4, width_m: 1.85, height_m: 1.5}
    - {kind: vehicle, s_m: 47, t_m: -4.0, length_m: 4.6, width_m: 1.9, height_m: 1.6}
survey: {sensor: mms, spacing_m: 0.03, noise_mm: 3, round_trips: 1, crs: "EPSG:28992"}
