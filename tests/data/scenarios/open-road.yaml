# A 60 m rural road for mapping raw car-roof LiDAR scans on an open road: no buildings,
# poles or parked cars beside it, only a grass verge (scan matching slides along such a
# road); ruts in both lanes. Straight for 25 m, then a 200 m-radius arc.
name: open-road
length_m: 60
alignment:
  - {straight: 25}
  - {arc: [35, 200]}
lanes_m: [-3.5, 0, 3.5]
vertical: [[0, 10], [60, 10.4]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.625, stations_m: [0, 60], depth_mm: [6, 16], width_m: 0.8}
  - {offset_m: -0.875, stations_m: [0, 60], depth_mm: [4, 12], width_m: 0.8}
  - {offset_m: 0.875, stations_m: [0, 60], depth_mm: [5, 10], width_m: 0.8}
  - {offset_m: 2.625, stations_m: [0, 60], depth_mm: [8, 14], width_m: 0.8}
roughness: A
roadside: {shoulder_m: 0.5, curb_mm: 0}
survey: {sensor: vlp16, round_trips: 1, pose_error_m: 0.02, crs: "EPSG:28992"}
