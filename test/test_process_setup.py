"""Tests of ``core.process_setup``: one OpenCV thread per process unless the environment says."""

import os
import subprocess
import sys

import pytest

from vspeed_ros.core.process_setup import DEFAULT_OPENCV_THREADS, OPENCV_THREADS_VARIABLE

_SCRIPT = """
import cv2
from vspeed_ros.core.process_setup import setup_frame_process
print(cv2.getNumThreads(), setup_frame_process()['opencv_threads'], cv2.getNumThreads())
"""


def thread_counts(opencv_threads: str | None) -> list[int]:
    """Return OpenCV's thread count before, as reported by, and after the setup."""
    env = {k: v for k, v in os.environ.items() if k != OPENCV_THREADS_VARIABLE}
    if opencv_threads is not None:
        env[OPENCV_THREADS_VARIABLE] = opencv_threads
    result = subprocess.run([sys.executable, '-c', _SCRIPT], env=env, capture_output=True,
                            text=True, timeout=120, check=True)
    return [int(n) for n in result.stdout.split()]


def test_one_opencv_thread_by_default():
    before, reported, after = thread_counts(None)
    if before == DEFAULT_OPENCV_THREADS:
        pytest.skip(f'OpenCV starts with {before} thread here: nothing to change')
    assert reported == after == DEFAULT_OPENCV_THREADS


def test_opencv_threads_from_the_environment_are_kept():
    assert thread_counts('3') == [3, 3, 3]
