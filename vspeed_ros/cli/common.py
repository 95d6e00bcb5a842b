"""
What the offline tools share: turning an expected failure into one line and an exit status.

A command body raises one of its input errors (a bad file, option or
calibration); the tool prints ``PROG: [error: ]MESSAGE`` on stderr and exits
with its status, never a traceback. Ctrl-C (and, where the tool maps it so,
SIGTERM) ends the run with one line and status 130.
"""

import sys
from typing import Callable

#: Exit status of a run ended by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


def run_reporting_errors(prog: str, command: Callable[[], int],
                         errors: tuple[type[BaseException], ...], status: int, *,
                         label: str = 'error: ', interrupted: str | None = None) -> int:
    """
    Run a command body; report its input errors as one stderr line and a status.

    Parameters
    ----------
    prog : str
        Program name that starts every message.
    command : callable
        The body; returns the exit status of a run that got to its end.
    errors : tuple of exception classes
        Exceptions that mean bad input; any other propagates.
    status : int
        Exit status returned for those.
    label : str, optional
        Text between ``PROG: `` and the exception's message (default ``'error: '``).
    interrupted : str, optional
        Message printed as ``PROG: MESSAGE`` when the run is interrupted
        (``KeyboardInterrupt``), then :data:`EXIT_INTERRUPTED` is returned;
        None lets the interrupt propagate.

    Returns
    -------
    int
        The command's status, ``status`` on a bad input, or 130 when interrupted.

    """
    try:
        return command()
    except errors as err:
        print(f'{prog}: {label}{err}', file=sys.stderr)
        return status
    except KeyboardInterrupt:
        if interrupted is None:
            raise
        print(f'{prog}: {interrupted}', file=sys.stderr)
        return EXIT_INTERRUPTED
