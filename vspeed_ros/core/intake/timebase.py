"""
Frame time stamps checked before they reach a speed.

Speeds divide by the time between frames, so a frame whose stamp repeats the
previous one (a duplicated frame) or goes back in time (reordered or broken
stamps) is dropped and counted: no division by zero, no negative speed. A
jump far back (a bag played again, a looped file) starts the time line
afresh, and the tracker resets on it.
"""

from dataclasses import dataclass
from enum import Enum
import math


class StampVerdict(Enum):
    """What to do with a frame, given its stamp."""

    #: Newer than the last accepted stamp: use it.
    OK = 'ok'
    #: Same time as the last accepted stamp: drop it.
    DUPLICATE = 'duplicate'
    #: A little before the last accepted stamp: drop it.
    BACKWARD = 'backward'
    #: Far before the last accepted stamp: use it and reset every track.
    RESET = 'reset'
    #: Not a finite number: drop it.
    INVALID = 'invalid'


@dataclass
class StampCounts:
    """
    Frames seen by a :class:`Timebase`, by verdict.

    Attributes
    ----------
    accepted, duplicate, backward, reset, invalid : int
        Number of stamps judged so; ``reset`` stamps are counted in
        ``accepted`` too.

    """

    accepted: int = 0
    duplicate: int = 0
    backward: int = 0
    reset: int = 0
    invalid: int = 0

    @property
    def dropped(self) -> int:
        """
        Return the number of frames dropped for their stamp.

        Returns
        -------
        int
            ``duplicate + backward + invalid``.

        """
        return self.duplicate + self.backward + self.invalid


class Timebase:
    """
    Judge each frame's stamp against the last accepted one.

    Parameters
    ----------
    backward_reset_s : float
        A stamp at least this many seconds before the last accepted one is a
        restart (:attr:`StampVerdict.RESET`); a smaller step back is dropped.
    min_step_s : float
        Stamps closer than this to the last accepted one are duplicates
        (guards against rounding of presentation times).

    """

    def __init__(self, backward_reset_s: float = 1.0, min_step_s: float = 1e-6) -> None:
        if not backward_reset_s >= 0.0 or not min_step_s >= 0.0:
            raise ValueError(f'Timebase: backward_reset_s ({backward_reset_s}) and '
                             f'min_step_s ({min_step_s}) must be >= 0')
        self.backward_reset_s = float(backward_reset_s)
        self.min_step_s = float(min_step_s)
        self.last_stamp: float | None = None
        self.counts = StampCounts()

    def peek(self, stamp: float) -> StampVerdict:
        """
        Judge a stamp without accepting it.

        Parameters
        ----------
        stamp : float
            Time of the frame in seconds.

        Returns
        -------
        StampVerdict
            The verdict :meth:`check` would give.

        """
        if not math.isfinite(stamp):
            return StampVerdict.INVALID
        if self.last_stamp is None:
            return StampVerdict.OK
        step = stamp - self.last_stamp
        if abs(step) < self.min_step_s:
            return StampVerdict.DUPLICATE
        if step > 0.0:
            return StampVerdict.OK
        if -step >= self.backward_reset_s and self.backward_reset_s > 0.0:
            return StampVerdict.RESET
        return StampVerdict.BACKWARD

    def check(self, stamp: float) -> StampVerdict:
        """
        Judge a stamp, accept it when usable and count the verdict.

        Parameters
        ----------
        stamp : float
            Time of the frame in seconds.

        Returns
        -------
        StampVerdict
            OK or RESET when the frame is to be used (RESET: end every track
            first), otherwise the reason it is dropped.

        """
        verdict = self.peek(stamp)
        if verdict in (StampVerdict.OK, StampVerdict.RESET):
            self.last_stamp = float(stamp)
            self.counts.accepted += 1
            if verdict is StampVerdict.RESET:
                self.counts.reset += 1
        else:
            setattr(self.counts, verdict.value, getattr(self.counts, verdict.value) + 1)
        return verdict

    def reset(self) -> None:
        """Forget the last stamp (the counts are kept)."""
        self.last_stamp = None
