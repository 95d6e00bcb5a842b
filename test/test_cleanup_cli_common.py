"""The shared error/exit handling of the offline tools (vspeed_ros.cli.common)."""

from typing import Callable

import pytest

from vspeed_ros.cli.common import EXIT_INTERRUPTED, run_reporting_errors


def _raise(exc: BaseException) -> Callable[[], int]:
    def command() -> int:
        raise exc
    return command


def test_success_returns_the_command_status(capsys: pytest.CaptureFixture) -> None:
    assert run_reporting_errors('tool', lambda: 3, (ValueError,), 1) == 3
    assert capsys.readouterr().err == ''


def test_expected_error_is_one_line_and_status(capsys: pytest.CaptureFixture) -> None:
    status = run_reporting_errors('tool', _raise(ValueError('in.avi: broken')), (ValueError,), 2)
    assert status == 2
    assert capsys.readouterr().err == 'tool: error: in.avi: broken\n'


def test_label_can_be_left_out(capsys: pytest.CaptureFixture) -> None:
    status = run_reporting_errors('tool', _raise(KeyError('k')), (KeyError,), 1, label='')
    assert status == 1
    assert capsys.readouterr().err == "tool: 'k'\n"


def test_other_errors_propagate() -> None:
    with pytest.raises(OSError):
        run_reporting_errors('tool', _raise(OSError('disk')), (ValueError,), 1)


def test_interrupt_reported_only_when_asked(capsys: pytest.CaptureFixture) -> None:
    status = run_reporting_errors('tool', _raise(KeyboardInterrupt()), (ValueError,), 1,
                                  interrupted='interrupted')
    assert status == EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == 'tool: interrupted\n'
    with pytest.raises(KeyboardInterrupt):
        run_reporting_errors('tool', _raise(KeyboardInterrupt()), (ValueError,), 1)
