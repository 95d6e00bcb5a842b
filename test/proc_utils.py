"""
Helpers for tests that start processes and wait on DDS: bounded, never a bare sleep.

Every child inherits ``os.environ`` (conftest sets loopback-only discovery and
a domain id of the test run's own) and is always stopped in ``finally``.
"""

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Callable, Iterator

from ament_index_python.packages import get_package_prefix


def executable(name: str) -> str:
    """
    Locate an installed vspeed_ros program, as `ros2 run` does.

    Parameters
    ----------
    name : str
        Console entry point name, e.g. ``'flow_node'``.

    Returns
    -------
    str
        ``<prefix>/lib/vspeed_ros/<name>``.

    """
    return str(Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros' / name)


def wait_for(predicate: Callable[[], bool], timeout: float, poll: float = 0.05,
             spin: Callable[[float], None] | None = None) -> bool:
    """
    Poll ``predicate`` until it is true or ``timeout`` seconds pass.

    Parameters
    ----------
    predicate : callable
        Condition to wait for.
    timeout : float
        Upper bound of the wait in seconds.
    poll : float
        Interval between checks; passed to ``spin`` when given.
    spin : callable, optional
        Called with ``poll`` between checks instead of sleeping (e.g. an
        executor's ``spin_once``), so callbacks run while waiting.

    Returns
    -------
    bool
        Whether the predicate became true in time.

    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if spin is not None:
            spin(poll)
        else:
            time.sleep(poll)
    return predicate()


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
    """
    Send ``sig`` to a child and wait for it to exit; kill it if it does not.

    Parameters
    ----------
    proc : subprocess.Popen
        The child.
    sig : int
        Signal to send first (SIGINT is Ctrl-C).
    timeout : float
        Seconds to wait before SIGKILL.

    Returns
    -------
    int
        The child's exit status (negative for a kill).

    """
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    return proc.returncode


@contextlib.contextmanager
def running(args: list[str], **kwargs) -> Iterator[subprocess.Popen]:
    """
    Run a child process for the duration of a ``with`` block.

    Parameters
    ----------
    args : list of str
        Command line.
    **kwargs
        Passed to :class:`subprocess.Popen` (stdout/stderr default to pipes).

    Yields
    ------
    subprocess.Popen
        The running child; it is stopped (SIGINT, then SIGKILL) on exit.

    """
    kwargs.setdefault('env', os.environ.copy())
    kwargs.setdefault('stdout', subprocess.PIPE)
    kwargs.setdefault('stderr', subprocess.PIPE)
    kwargs.setdefault('text', True)
    proc = subprocess.Popen(args, **kwargs)
    try:
        yield proc
    finally:
        stop(proc)
