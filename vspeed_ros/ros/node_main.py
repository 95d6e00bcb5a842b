"""
The ``main()`` of every vspeed_ros node: arguments, spinning, a clean shutdown.

:func:`run_nodes` is the Jazzy demo ``main()`` shape, with a ``--help``
that lists the parameters without starting ROS; :func:`non_ros_args`,
:func:`shutdown_executor` and :func:`interrupted` serve the other ROS
programs (bag tools) too.
"""

import argparse
import signal
import sys
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from vspeed_ros.core.pipeline.params import ParamSpec
from vspeed_ros.core.pipeline.process_setup import setup_frame_process
from vspeed_ros.ros.node_params import format_parameters


def ros_args_error(err: Exception) -> str:
    """
    Return the first line of an rcl argument error without rcl's source locations.

    Parameters
    ----------
    err : Exception
        The ``RCLInvalidROSArgsError`` of ``remove_ros_args`` or ``rclpy.init``.

    Returns
    -------
    str
        For example ``Couldn't parse params file: '--params-file x.yaml'.
        Error: Error opening YAML file``.

    """
    text = ' '.join(str(err).split())
    text = text.removeprefix('Failed to parse ROS arguments: ')
    # rcl appends ", at /path/file.c:NNN" for every frame of its error stack.
    return text.split(', at ')[0].strip()


def non_ros_args(prog: str, argv: list[str]) -> list[str] | None:
    """
    Return the arguments of a command line outside ``--ros-args``, or None if those are bad.

    A missing or unparsable ``--params-file`` (rcl also refuses YAML
    aliases) is reported as one line, ``PROG: invalid ROS arguments: ...``,
    on stderr; the caller then exits with status 1.

    Parameters
    ----------
    prog : str
        Program name for the message.
    argv : list of str
        Command line including the program name.

    Returns
    -------
    list of str or None
        The non-ROS arguments after the program name; None after an error.

    """
    try:
        return remove_ros_args(argv)[1:]
    except _rclpy.RCLInvalidROSArgsError as err:
        print(f'{prog}: invalid ROS arguments: {ros_args_error(err)}', file=sys.stderr)
        return None


def shutdown_executor(executor: Executor | None) -> None:
    """
    Shut an executor down while its context still exists.

    An executor and its nodes reference each other, so without this the
    executor is freed by the cycle collector at interpreter exit, after the
    context: its ``__del__`` then fails on the destroyed SIGINT guard
    condition and prints a traceback (``InvalidHandle``) on a clean exit.

    Parameters
    ----------
    executor : rclpy.executors.Executor or None
        The executor; None does nothing.

    """
    if executor is None:
        return
    try:
        executor.shutdown(timeout_sec=1.0)
    except InvalidHandle:
        # The signal's shutdown destroyed a guard condition first: nothing left to free.
        pass


def interrupted(err: BaseException) -> bool:
    """
    Tell whether an exception was caused by Ctrl-C (a KeyboardInterrupt in its chain).

    A SIGINT that arrives while a numba-compiled function runs raises the
    KeyboardInterrupt inside numba, which re-raises it as a ``SystemError``
    ("returned a result with an exception set") with the interrupt as its
    cause: that is a Ctrl-C too, not a failure.

    Parameters
    ----------
    err : BaseException
        The exception caught.

    Returns
    -------
    bool
        True when ``err`` or one of its causes or contexts is a
        KeyboardInterrupt.

    """
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return False


#: Signals this process received (recorded by :func:`record_stop_signals`).
STOP_SIGNALS_SEEN: list[int] = []


def _record_interrupt(signum: int, frame: object) -> None:
    """Record a SIGINT, then raise KeyboardInterrupt as Python's own handler does."""
    STOP_SIGNALS_SEEN.append(signum)
    raise KeyboardInterrupt


def _record_terminate(signum: int, frame: object) -> None:
    """Record a SIGTERM (rclpy's handler, which runs first, shuts the context down)."""
    STOP_SIGNALS_SEEN.append(signum)


def record_stop_signals() -> None:
    """
    Record SIGINT and SIGTERM before ``rclpy.init`` installs its handlers.

    rclpy's handlers shut the context down and then call the Python handler
    that was installed before them, so these see every stop signal. A
    signal can reach the Python handler while a take converts a message,
    before rclpy's deferred shutdown is visible: the take then fails with a
    plain RuntimeError ("Unable to convert call argument") while
    ``rclpy.ok()`` is still True (seen once in a 60 s soak under load). The
    record tells that shutdown from a real error. Handlers that a program
    installed itself are kept.

    """
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _record_interrupt)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _record_terminate)


def run_nodes(make_nodes: Callable[[], list[Node]], args: list[str] | None, prog: str,
              description: str, specs: Sequence[ParamSpec],
              until: Callable[[], Future] | None = None) -> int:
    """
    Run nodes on one executor until Ctrl-C: the ``main()`` of every vspeed_ros node.

    ``--help`` prints the usage and the parameter table and returns 0
    without starting ROS. Otherwise: ``rclpy.init(args=...)``, build the
    nodes, spin, and on ``KeyboardInterrupt`` or ``ExternalShutdownException``
    destroy the nodes (they flush reports there) and ``rclpy.try_shutdown()``.
    A ``ValueError`` while building (a bad parameter or file) is printed as
    one line on stderr and gives exit status 1.

    Parameters
    ----------
    make_nodes : callable
        Builds the nodes after ``rclpy.init``.
    args : list of str or None
        Command line including the program name (``sys.argv`` when None).
    prog : str
        Program name for the usage line.
    description : str
        One paragraph for ``--help``.
    specs : sequence of ParamSpec
        The parameters listed by ``--help``.
    until : callable, optional
        Returns a future (after ``make_nodes``); spinning also ends when it
        completes (an input that is done).

    Returns
    -------
    int
        Exit status.

    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=prog, description=description, epilog=format_parameters(specs),
        usage=f'{prog} [-h] [--ros-args [-r from:=to] [-p name:=value] '
              f'[--params-file FILE] ...]',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    own_args = non_ros_args(prog, argv)
    if own_args is None:
        return 1
    parser.parse_args(own_args)
    setup_frame_process()
    record_stop_signals()
    rclpy.init(args=argv)
    nodes: list[Node] = []
    executor = None
    try:
        nodes = make_nodes()
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        if until is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(until())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGINT/SIGTERM invalidate the context at once, even under a running callback
        # (its publish fails: RCLError) or a take (rclpy's binding then fails to convert
        # the message: a plain RuntimeError): that is a shutdown too, also while the
        # context still reads valid. With the context valid and no signal, a real error.
        if rclpy.ok() and not STOP_SIGNALS_SEEN:
            raise
    except SystemError as err:
        # Ctrl-C while a numba kernel runs: numba wraps the KeyboardInterrupt.
        if not interrupted(err):
            raise
    except ValueError as err:
        print(f'{prog}: {err}', file=sys.stderr)
        return 1
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        shutdown_executor(executor)
        rclpy.try_shutdown()
    return 0


def node_main(make_node: Callable[[], Node], prog: str, description: str,
              specs: Sequence[ParamSpec]) -> Callable[[list[str] | None], int]:
    """
    Return the ``main()`` of a program that runs one node until Ctrl-C.

    Parameters
    ----------
    make_node : callable
        Builds the node (after ``rclpy.init``).
    prog : str
        Program name for the usage line and the messages.
    description : str
        One paragraph for ``--help``.
    specs : sequence of ParamSpec
        The parameters listed by ``--help``.

    Returns
    -------
    callable
        ``main(args=None) -> int``: runs the node with :func:`run_nodes` on
        ``args`` (the command line, ``sys.argv`` when None) and returns the
        exit status, 0, or 1 for a bad parameter or file.

    """
    def main(args: list[str] | None = None) -> int:
        return run_nodes(lambda: [make_node()], args, prog, description, specs)

    main.__doc__ = f'Run {prog} until Ctrl-C; return the exit status (see node_main).'
    return main
