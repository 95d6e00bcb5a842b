"""A video frame with its time stamp: the unit every source yields."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    """
    One image of a sequence.

    Attributes
    ----------
    image : numpy.ndarray
        ``(H, W)`` mono or ``(H, W, 3)`` BGR image, uint8 unless stated.
    stamp : float
        Time of the image in seconds (presentation time of a video, header
        stamp of a ROS message, capture time of a live source). Speeds are
        computed from stamps, never from a nominal frame rate.
    index : int
        0-based index of the frame in its input (the report's ``frame``).

    """

    image: np.ndarray
    stamp: float
    index: int
