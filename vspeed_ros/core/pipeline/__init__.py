"""
The per-frame pipeline on top of the stages, its parameters and its process.

The three steps of a frame, flow, blobs and tracking, that also run one per
node (``frame_pipeline``); the one parameter schema of every stage
(``params``); the process-wide settings of a frame-processing process
(``process_setup``).

May import: formats, intake, flow, motion, camera, tracking, output.
"""
