"""
Vehicles on the road: tracks and their speeds.

Multi-vehicle tracking, Kalman filters on the road and Hungarian assignment
(``tracking``); the image point of a blob mapped to the road
(``measure_point``); a vehicle's speed and heading over its measured track
(``speed``); the live speed of a track with its standard deviation
(``live_speed``).

May import: formats, intake, flow, motion, camera.
"""
