# A 60 m street for mapping raw car-roof LiDAR scans: buildings on both sides whose fronts
# step and break, parked cars, poles, pedestrians and trees; ruts in every lane.
name: mapping-street
length_m: 60
alignment:
  - {straight: 30}
  - {arc: [30, 300]}
lanes_m: [-3.5, 0, 3.5]
vertical: [[0, 10], [60, 10.3]]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {offset_m: -2.625, stations_m: [0, 60], depth_mm: [6, 16], width_m: 0.8}
  - {offset_m: -0.875, stations_m: [0, 60], depth_mm: [4, 12], width_m: 0.8}
  - {offset_m: 0.875, stations_m: [0, 60], depth_mm: [5, 10], width_m: 0.8}
  - {offset_m: 2.625, stations_m: [0, 60], depth_mm: [8, 14], width_m: 0.8}
roughness: A
roadside: {shoulder_m: 0.3, curb_mm: 150, sidewalk_m: 2}
clutter:
  random: {walls: buildings, parked_per_100m: 6, moving_per_pass: 1, pedestrians_per_100m: 4,
           pole_spacing_m: 15, vegetation_per_100m: 6, debris: 0}
survey: {sensor: vlp16, round_trips: 2, pose_error_m: 0.02, crs: "EPSG:28992"}
