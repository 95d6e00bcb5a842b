"""
Reading the package's text inputs (YAML, CSV) with one-line errors that name the file.

Every reader of a user file goes through here, so a missing path, a
directory, binary garbage (bytes that are not UTF-8) and broken YAML all give
a ``ValueError`` whose message is one line: the file, then the problem. YAML
is only ever read with ``yaml.safe_load`` (no object construction).
"""

from pathlib import Path
from typing import Any

import yaml


def read_text_file(path: str | Path, what: str = 'file') -> str:
    """
    Read a UTF-8 text file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str, optional
        What it is, for the message (``'calibration file'``).

    Returns
    -------
    str
        Its text.

    Raises
    ------
    ValueError
        ``'<path>: cannot read <what> (<reason>)'`` for a missing file, a
        directory, no permission, or bytes that are not UTF-8 text.

    """
    try:
        return Path(path).read_text(encoding='utf-8')
    except UnicodeDecodeError as err:
        raise ValueError(f'{path}: cannot read {what} (not UTF-8 text: byte '
                         f'{err.start})') from err
    except OSError as err:
        raise ValueError(f'{path}: cannot read {what} ({err.strerror or err})') from err


def yaml_error_line(err: yaml.YAMLError) -> str:
    """
    Return a YAML error as one line: the problem and where.

    Parameters
    ----------
    err : yaml.YAMLError
        The parser's error.

    Returns
    -------
    str
        ``'<problem> at line L, column C'`` (1-based), or the error's first
        line when it carries no position.

    """
    problem = getattr(err, 'problem', None)
    mark = getattr(err, 'problem_mark', None)
    if problem and mark is not None:
        return f'{problem} at line {mark.line + 1}, column {mark.column + 1}'
    return ' '.join(str(err).split())


def load_yaml_file(path: str | Path, what: str = 'file') -> Any:
    """
    Read a YAML file with ``yaml.safe_load``.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str, optional
        What it is, for the message.

    Returns
    -------
    object
        The parsed document (None for an empty file).

    Raises
    ------
    ValueError
        One line naming the file: unreadable (see :func:`read_text_file`) or
        not valid YAML (with the line and column).

    """
    text = read_text_file(path, what)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f'{path}: {what} is not valid YAML ({yaml_error_line(err)})') from err
