"""
What is written and shown: reports, plots, the overlay, output files.

Per-vehicle reports in JSON, CSV and tables and the accuracy table
(``report``) and the report file that rotates as vehicles finish
(``report_rotation``); trajectory and speed plots (``plots``); the tracking
evidence drawn on a frame (``overlay``); output files that are never
half-written (``output_files``).

May import: formats, intake, flow, motion, camera, tracking.
"""
