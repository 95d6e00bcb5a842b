# Example vspeed_ros calibration file (a superset of the ROS camera_calibration
# YAML; see docs/calibration.md). A 640x480 camera 8 m above the road, 3 m to
# the left of the first lane line, looking 30 m down a two-lane road.
# Road frame: metres, z up, y along the road, x across it, road plane z = 0.
#
# Made with:
#   calibrate intrinsics --images 'chessboard/*.jpg' --board 9x6 -o camera.yaml
#   calibrate road --intrinsics camera.yaml --points points.csv \
#       --reference 356.92,407.90,296.99,270.70,12.0 -o example_road.yaml
image_width: 640
image_height: 480
camera_name: road_cam
camera_matrix:
  rows: 3
  cols: 3
  data: [536.07, 0.0, 342.37, 0.0, 536.02, 235.54, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.2651, -0.0467, 0.00183, -0.00031, 0.2523]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [536.07, 0.0, 342.37, 0.0, 0.0, 536.02, 235.54, 0.0, 0.0, 0.0, 1.0, 0.0]
# Lane-line corners measured with a tape on the road (x across, y along), and
# where they are in the image (pixel centres, distorted image as recorded).
# With camera_matrix given, the camera pose is solved from them
# (mode pose_from_points). Instead, a known pose can be given as
#   extrinsics: {rotation: {rows: 3, cols: 3, data: [...]}, translation: [tx, ty, tz]}
ground_points:
  - {pixel: [376.75, 451.86], world: [0.0, 10.0]}
  - {pixel: [507.93, 428.53], world: [3.5, 10.0]}
  - {pixel: [614.26, 404.44], world: [7.0, 10.0]}
  - {pixel: [294.31, 264.43], world: [0.0, 25.0]}
  - {pixel: [363.38, 260.00], world: [3.5, 25.0]}
  - {pixel: [428.39, 255.64], world: [7.0, 25.0]}
  - {pixel: [269.43, 205.56], world: [0.0, 40.0]}
  - {pixel: [359.02, 201.67], world: [7.0, 40.0]}
# Optional: two road pixels whose distance was measured (the seed's ctod);
# road coordinates are multiplied by ctod = meters / calculated distance.
reference_distance:
  pixels: [[356.92, 407.90], [296.99, 270.70]]
  meters: 12.0
