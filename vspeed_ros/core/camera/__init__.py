"""
From image to road: camera models, calibration and the road plane.

Camera models that map pixels to the road and back (``camera``); the
calibration file and its mapping (``calibration``); the road plane from
ground points (``road_fit``); a full camera from that homography
(``self_calibration``) or from the traffic itself (``auto_calibration``);
intrinsics from chessboard photographs (``chessboard``); the road grid and
what a calibration shows a person checking it (``road_grid``,
``calibration_view``); the per-pixel scale from image to road motion
(``road_scale``).

May import: formats, intake, flow, motion.
"""
