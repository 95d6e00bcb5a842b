"""
Tests of ``core.pipeline.process_setup``: the OpenCV threads of a process.

One OpenCV thread per process unless the environment says.
"""

import os
import subprocess
import sys

import pytest

from vspeed_ros.core.pipeline.process_setup import DEFAULT_OPENCV_THREADS, OPENCV_THREADS_VARIABLE

_SCRIPT = """
import sys
import cv2
from vspeed_ros.core.pipeline.process_setup import setup_frame_process
# OpenCV cannot be asked before the setup when the variable is garbage.
before = cv2.getNumThreads() if sys.argv[1] == 'ask-before' else -1
print(before, setup_frame_process()['opencv_threads'], cv2.getNumThreads())
"""


def run_setup(opencv_threads: str | None,
              ask_before: bool = True) -> subprocess.CompletedProcess:
    """Run the setup in a new process with this ``OPENCV_FOR_THREADS_NUM`` (None: unset)."""
    env = {k: v for k, v in os.environ.items() if k != OPENCV_THREADS_VARIABLE}
    if opencv_threads is not None:
        env[OPENCV_THREADS_VARIABLE] = opencv_threads
    mode = 'ask-before' if ask_before else 'setup-first'
    return subprocess.run([sys.executable, '-c', _SCRIPT, mode], env=env, capture_output=True,
                          text=True, timeout=120, check=True)


def thread_counts(opencv_threads: str | None) -> list[int]:
    """Return OpenCV's thread count before, as reported by, and after the setup."""
    return [int(n) for n in run_setup(opencv_threads).stdout.split()]


def test_one_opencv_thread_by_default():
    before, reported, after = thread_counts(None)
    if before == DEFAULT_OPENCV_THREADS:
        pytest.skip(f'OpenCV starts with {before} thread here: nothing to change')
    assert reported == after == DEFAULT_OPENCV_THREADS


def test_opencv_threads_from_the_environment_are_kept():
    assert thread_counts('3') == [3, 3, 3]


def test_a_bad_opencv_thread_count_is_ignored_with_a_warning():
    # OpenCV itself throws `stoull` at its first parallel call on such a value.
    result = run_setup('abc', ask_before=False)
    assert [int(n) for n in result.stdout.split()] == [-1] + [DEFAULT_OPENCV_THREADS] * 2
    assert f"{OPENCV_THREADS_VARIABLE}='abc' is not a thread count" in result.stderr
