"""
The one interface of every optical-flow method, and its option checking.

A method is a :class:`FlowEstimator` subclass that lists its options in
``OPTIONS`` (name -> :class:`Option`) and implements ``_compute`` on two
float32 intensity images. The base class validates the options once, the
frames on every call, and keeps the previous flow for warm starts.
"""

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from vspeed_ros.core.flow.validation import validate_pair


@dataclass(frozen=True)
class Option:
    """
    Declaration of one keyword option of a flow method.

    Attributes
    ----------
    default : object
        Value used when the option is not given.
    kind : type
        ``int``, ``float``, ``bool`` or ``str``.
    low, high : float or None
        Inclusive bounds for numbers (``None``: unbounded).
    choices : tuple or None
        Allowed values for strings.
    odd : bool
        Integers must be odd (window sizes).
    doc : str
        One-line description, shown in errors and the docs.

    """

    default: Any
    kind: type
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    odd: bool = False
    doc: str = ''

    def check(self, name: str, value: Any) -> Any:
        """
        Return ``value`` converted to the option's type, or raise.

        Parameters
        ----------
        name : str
            Option name, for the message.
        value : object
            Value given by the caller.

        Returns
        -------
        object
            The value as ``kind``.

        Raises
        ------
        ValueError
            If the value has the wrong type or lies out of range.

        """
        if self.kind is bool:
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f'option {name}: expected true/false, got {value!r}')
            return bool(value)
        if self.kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ValueError(f'option {name}: expected one of {self.choices}, got {value!r}')
            return value
        if isinstance(value, (bool, np.bool_)) or not isinstance(
                value, (int, float, np.integer, np.floating)):
            raise ValueError(f'option {name}: expected a number, got {value!r}')
        if self.kind is int:
            if float(value) != int(value):
                raise ValueError(f'option {name}: expected an integer, got {value!r}')
            value = int(value)
        else:
            value = float(value)
            if not np.isfinite(value):
                raise ValueError(f'option {name}: must be finite, got {value!r}')
        if self.low is not None and value < self.low:
            raise ValueError(f'option {name}: {value} is below the minimum {self.low}')
        if self.high is not None and value > self.high:
            raise ValueError(f'option {name}: {value} is above the maximum {self.high}')
        if self.odd and value % 2 != 1:
            raise ValueError(f'option {name}: must be odd, got {value}')
        return value


class FlowEstimator:
    """
    Dense optical flow between two frames, one method with fixed options.

    Parameters
    ----------
    **options
        Keyword options of the method, see the subclass's ``OPTIONS``.

    Raises
    ------
    ValueError
        On an unknown option or an invalid value.

    """

    #: Method name as accepted by :func:`make_flow_estimator`.
    name: ClassVar[str] = ''
    #: Option declarations of the method.
    OPTIONS: ClassVar[dict[str, Option]] = {}

    def __init__(self, **options: Any) -> None:
        unknown = sorted(set(options) - set(self.OPTIONS))
        if unknown:
            raise ValueError(f'flow method {self.name!r}: unknown option(s) {unknown}; '
                             f'known: {sorted(self.OPTIONS)}')
        values = {key: spec.default for key, spec in self.OPTIONS.items()}
        for key, value in options.items():
            values[key] = self.OPTIONS[key].check(key, value)
        self._options = values
        self._previous: np.ndarray | None = None

    @property
    def options(self) -> dict[str, Any]:
        """
        Return the current options.

        Returns
        -------
        dict
            A copy of the option values, defaults filled in.

        """
        return dict(self._options)

    def reset(self) -> None:
        """Drop the warm-start state (the previous frame's flow)."""
        self._previous = None

    def compute(self, prev: np.ndarray, next_: np.ndarray) -> np.ndarray:
        """
        Estimate the flow that carries ``prev`` onto ``next_``.

        Parameters
        ----------
        prev, next_ : numpy.ndarray
            ``(H, W)`` mono or ``(H, W, 3)`` BGR frames of equal size,
            uint8, uint16 or float (0..1).

        Returns
        -------
        numpy.ndarray
            ``(H, W, 2)`` float32 flow in px/frame: ``[..., 0]`` is ``u``
            (along columns, x), ``[..., 1]`` is ``v`` (along rows, y), so
            ``next_(x + u, y + v) ~ prev(x, y)``. NaN marks pixels a method
            could not measure (Lucas-Kanade only).

        Raises
        ------
        ValueError
            If a frame is invalid or the sizes differ.
        KeyboardInterrupt
            When a signal interrupts the computation (also where numba would
            wrap it in a ``SystemError``).

        """
        first, second = validate_pair(prev, next_)
        initial = None
        if self._options.get('warm_start') and self._previous is not None \
                and self._previous.shape[:2] == first.shape:
            initial = self._previous
        try:
            flow = self._compute(first, second, initial)
        except SystemError as err:
            # Ctrl-C (or estimate's SIGTERM) whose KeyboardInterrupt is raised
            # while numba boxes a kernel's result comes out as "SystemError:
            # CPUDispatcher(...) returned a result with an exception set", the
            # interrupt as its cause: give the callers the interrupt they handle.
            if isinstance(err.__cause__, KeyboardInterrupt):
                raise err.__cause__ from None
            raise
        self._previous = flow
        return flow

    def _compute(self, first: np.ndarray, second: np.ndarray,
                 initial: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError

    def _warm_up(self) -> None:
        # One call on a small textured pair compiles (or loads from the numba
        # cache) every kernel, so the first real frame does not stall.
        rng = np.random.default_rng(0)
        image = rng.random((64, 96), dtype=np.float32)
        self._compute(image, np.roll(image, 1, axis=1), None)
        self.reset()
