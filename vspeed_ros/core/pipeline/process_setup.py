"""
Process-wide settings of a frame-processing process: allocator and OpenCV threads.

Every entry point that processes frames (the nodes, ``pipeline``,
``estimate``, ``simulate``, ``bag_play``) calls :func:`setup_frame_process`
once, before its first frame:

- the C allocator keeps freed frame-sized blocks for reuse
  (:func:`vspeed_ros.core.intake.allocator.keep_freed_memory`);
- OpenCV runs one thread per process. Its thread pool splits each call
  (bicubic remap, median filter, resize) over the cores and its workers
  spin while they wait for the next call: at 1280x720 on two cores a flow
  step took the same 30 ms with two threads as with one, and 39 ms of CPU
  instead of 31. A ROS graph already runs a process per node, so the cores
  are better spent on the other nodes. ``OPENCV_FOR_THREADS_NUM`` in the
  environment (OpenCV's own setting) takes precedence; a value that is not
  a thread count (OpenCV would throw ``stoull`` at its first parallel call)
  is removed with a warning on stderr, and the default applies.
"""

import os
import sys

import cv2

from vspeed_ros.core.intake.allocator import keep_freed_memory

#: OpenCV's environment variable for the size of its thread pool.
OPENCV_THREADS_VARIABLE = 'OPENCV_FOR_THREADS_NUM'
#: OpenCV threads per process unless the environment says otherwise.
DEFAULT_OPENCV_THREADS = 1


def setup_frame_process() -> dict[str, object]:
    """
    Apply the process-wide settings for frame processing.

    Returns
    -------
    dict
        ``freed_memory_kept`` (bool, see
        :func:`~vspeed_ros.core.intake.allocator.keep_freed_memory`) and
        ``opencv_threads`` (int, OpenCV's thread count now).

    """
    kept = keep_freed_memory()
    value = os.environ.get(OPENCV_THREADS_VARIABLE)
    if value is not None and not value.strip().isdigit():
        print(f'{OPENCV_THREADS_VARIABLE}={value!r} is not a thread count (0, 1, 2, ...): '
              f'ignored, OpenCV runs {DEFAULT_OPENCV_THREADS} thread', file=sys.stderr)
        # Unset before OpenCV reads it (at its first parallel call).
        del os.environ[OPENCV_THREADS_VARIABLE]
        value = None
    if value is None:
        cv2.setNumThreads(DEFAULT_OPENCV_THREADS)
    return {'freed_memory_kept': kept, 'opencv_threads': cv2.getNumThreads()}
