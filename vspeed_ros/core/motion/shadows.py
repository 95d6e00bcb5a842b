"""
Shadow test: whether a part of a moving region is a shadow, not a vehicle.

A vehicle's cast shadow (and its own shaded side) moves with it and is
foreground to the background model; where it lies beside the vehicle across
the motion, the cut between vehicles abreast
(:mod:`vspeed_ros.core.motion.vehicle_hulls`) may cut it off as a vehicle of
its own. A shadow darkens what lies under it and brings no texture of its
own; a vehicle replaces the road with its own edges (outline, windows,
lights). So a part whose pixels ``I`` against the background model ``B``
(ratio ``rho = (I + 1) / (B + 1)``) satisfy::

    SHADOW_DARKEST <= median(rho) <= SHADOW_LIGHTEST
    quantile(rho, 0.9) <= 1                     (darker almost everywhere)
    corr(I, B) >= SHADOW_CORRELATION            (the road's texture shows through)
    mean |grad I| <= SHADOW_TEXTURE mean |grad B|   (no edges of its own)

is a shadow (Sobel gradients over the part's pixels). A shadow scales the
road's grey levels and gradient by ``rho < 1`` and adds only its outline; a
car, dark or light, hides the road (correlation near 0) and has several
times the gradient of the road it covers. Measured on the rendered scenes
(urban, robust_highway): shadows and a truck's shaded side correlate 0.44-0.8
with the background and have 0.9-1.5 times its gradient; cars 0.5 at most
and 2.3 times and more. A shadow on a road without texture correlates by
chance only: it is taken for a vehicle (the cut is made, as without the
test).
"""

from typing import Callable

import cv2
import numpy as np

#: Darkest median ratio of a shadow to the background (darker: a black vehicle).
SHADOW_DARKEST = 0.2
#: Lightest median ratio of a shadow to the background.
SHADOW_LIGHTEST = 0.9
#: Share of a shadow's pixels at least this dark: ``quantile(rho, 0.9) <= 1``.
SHADOW_DARK_QUANTILE = 0.9
#: Least correlation of a shadow's grey levels with the background's under it.
SHADOW_CORRELATION = 0.4
#: Most mean gradient of a shadow as a multiple of the background's under it.
SHADOW_TEXTURE = 1.8


def is_shadow(gray: np.ndarray, background: np.ndarray, gradient: np.ndarray,
              background_gradient: np.ndarray) -> bool:
    """
    Tell whether a part's pixels are a shadow on the background.

    Parameters
    ----------
    gray, background : numpy.ndarray
        ``(N,)`` grey levels of the part's pixels in the frame and in the
        background model.
    gradient, background_gradient : numpy.ndarray
        ``(N,)`` gradient magnitudes there, of the frame and of the
        background.

    Returns
    -------
    bool
        True when the part is darker than the background, almost everywhere,
        shows the background's texture and has no edges of its own (see the
        module's note); False for no pixels.

    """
    if len(gray) == 0:
        return False
    gray, background = np.asarray(gray, np.float64), np.asarray(background, np.float64)
    ratio = (gray + 1.0) / (background + 1.0)
    median, dark = np.quantile(ratio, [0.5, SHADOW_DARK_QUANTILE])
    if not SHADOW_DARKEST <= median <= SHADOW_LIGHTEST or dark > 1.0:
        return False
    spread = gray.std() * background.std()
    if not spread > 0.0:
        return False
    correlation = float(np.mean((gray - gray.mean()) * (background - background.mean()))) / spread
    if correlation < SHADOW_CORRELATION:
        return False
    return float(np.mean(gradient)) <= SHADOW_TEXTURE * float(np.mean(background_gradient))


def _gradient(gray: np.ndarray) -> np.ndarray:
    """Return the Sobel gradient magnitude of a grey image, float32."""
    image = gray.astype(np.float32)
    return cv2.magnitude(cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3),
                         cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3))


class ShadowTest:
    """
    The shadow test of parts of one frame, against its background model.

    Parameters
    ----------
    gray : numpy.ndarray
        ``(H, W)`` uint8 grey frame.
    background : numpy.ndarray or callable
        ``(H, W)`` uint8 grey background, or a function of no arguments that
        returns it (called once, on the first test: most frames test no part).

    """

    def __init__(self, gray: np.ndarray,
                 background: np.ndarray | Callable[[], np.ndarray | None]) -> None:
        self.gray = gray
        self._background = background

    def background(self) -> np.ndarray | None:
        """Return the grey image of the background model, or None where there is none."""
        if callable(self._background):
            self._background = self._background()
        return self._background

    def __call__(self, us: np.ndarray, vs: np.ndarray) -> bool:
        """
        Tell whether the pixels ``(us, vs)`` of the frame are a shadow.

        Parameters
        ----------
        us, vs : numpy.ndarray
            ``(N,)`` integer column and row of each pixel of the part.

        Returns
        -------
        bool
            :func:`is_shadow` of those pixels; False without a background.

        """
        background = self.background()
        if background is None or len(us) == 0 or background.shape != self.gray.shape:
            return False
        height, width = self.gray.shape
        # The gradients on the part's box grown by the Sobel kernel's reach.
        x0, y0 = max(0, int(us.min()) - 1), max(0, int(vs.min()) - 1)
        x1, y1 = min(width, int(us.max()) + 2), min(height, int(vs.max()) + 2)
        gray, back = self.gray[y0:y1, x0:x1], background[y0:y1, x0:x1]
        rows, cols = vs - y0, us - x0
        return is_shadow(gray[rows, cols], back[rows, cols], _gradient(gray)[rows, cols],
                         _gradient(back)[rows, cols])
