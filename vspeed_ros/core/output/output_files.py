"""
Output files that are never half-written and never replace what is not ours.

Every file vspeed_ros writes (reports, CSVs, plots) goes through
:func:`atomic_output`: the content is written to a temporary file in the same
folder and renamed over the target with :func:`os.replace`, so a crash leaves
either the old file or the new one, never a truncated one. An existing file
is replaced only when this process wrote it before or the caller says so.

:func:`check_writable` is called by every tool before its work on each of
its output paths (``estimate``, ``simulate``, ``video_to_bag``,
``bag_record``, speed_node's report), so a path that cannot be written is
refused at once, not after the whole video was processed.
"""

import contextlib
import os
from pathlib import Path
import tempfile
from typing import Iterator

#: Resolved paths this process has written: it may rewrite them freely
#: (speed_node rewrites its report on every finished vehicle).
_CREATED: set[str] = set()


class OutputPathError(ValueError):
    """An output path that cannot be written; the message starts with the path."""


def check_writable(path: str | Path, *, directory: bool = False,
                   what: str = 'output') -> Path:
    """
    Refuse, before any work, an output path that cannot be written.

    The nearest folder of ``path`` that exists (the folders in between are
    created by the writers) must be a directory in which this process can
    create a file: one is created there and removed, which is the only test
    that holds for every user (root included) and file system (read-only
    mounts, ``/proc``).

    Parameters
    ----------
    path : str or pathlib.Path
        Output file, or output directory when ``directory`` is True.
    directory : bool, optional
        ``path`` is a directory to create or write into (a plots folder, a
        bag); a file already there is refused.
    what : str, optional
        What the path is, for the message (``'--report'``).

    Returns
    -------
    pathlib.Path
        The path.

    Raises
    ------
    OutputPathError
        An empty path, a file where a directory is wanted or the reverse, a
        parent that is a file, or a folder where no file can be created.

    """
    if not str(path).strip():
        raise OutputPathError(f'{what}: the path is empty')
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise OutputPathError(f'{path}: {what} must be a directory, and this is a file')
    if not directory and path.is_dir():
        raise OutputPathError(f'{path}: {what} is a directory, not a file')
    folder = path if directory else path.parent
    folder = folder if str(folder) else Path('.')
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OutputPathError(f'{path}: cannot write {what} there: {folder} is not a directory')
    try:
        fd, probe = tempfile.mkstemp(prefix='.vspeed-write-check-', dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise OutputPathError(f'{path}: cannot write {what} there: {folder}: '
                              f'{err.strerror or err}') from None
    return path


def check_overwrite(path: str | Path, overwrite: bool) -> Path:
    """
    Refuse an output path that exists and was not written by this process.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file.
    overwrite : bool
        Allow replacing a file this process did not write.

    Returns
    -------
    pathlib.Path
        The path.

    Raises
    ------
    FileExistsError
        When the file exists, is not ours and ``overwrite`` is False.

    """
    path = Path(path)
    if path.exists() and not overwrite and str(path.resolve()) not in _CREATED:
        raise FileExistsError(f'{path}: exists and was not written by this run '
                              f'(use --force to overwrite)')
    return path


@contextlib.contextmanager
def atomic_output(path: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """
    Yield a temporary path to write; rename it over ``path`` on success.

    Parameters
    ----------
    path : str or pathlib.Path
        Final output file; its folder is created.
    overwrite : bool
        Allow replacing a file this process did not write.

    Yields
    ------
    pathlib.Path
        A temporary file beside ``path`` (same suffix, so writers that pick
        a format from the name work). It is removed if the block raises, and
        nothing replaces ``path`` if the block leaves it empty.

    Raises
    ------
    FileExistsError
        As :func:`check_overwrite`.

    """
    path = check_overwrite(path, overwrite)
    folder = path.parent if str(path.parent) else Path('.')
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.stem}.', suffix=f'.tmp{path.suffix}', dir=folder)
    os.close(fd)
    try:
        yield Path(tmp)
        if os.path.getsize(tmp) == 0:
            # Nothing was written (e.g. a video whose first frame never came):
            # the target is left as it was.
            os.unlink(tmp)
            return
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _CREATED.add(str(path.resolve()))


def write_text_atomic(path: str | Path, text: str, overwrite: bool = False) -> Path:
    """
    Write text to a file atomically.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file.
    text : str
        Content.
    overwrite : bool
        Allow replacing a file this process did not write.

    Returns
    -------
    pathlib.Path
        The path written.

    """
    with atomic_output(path, overwrite) as tmp:
        with open(tmp, 'w', newline='') as handle:
            handle.write(text)
    return Path(path)
