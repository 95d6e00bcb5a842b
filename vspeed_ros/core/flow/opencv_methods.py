"""
OpenCV's Farneback and DIS optical flow behind the common interface.

Both are baselines for the Horn-Schunck and Lucas-Kanade methods; they take
8-bit images, so the 0..1 intensity is rounded to 0..255 first.
"""

import cv2
import numpy as np

from vspeed_ros.core.flow.base import FlowEstimator, Option


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(image * 255.0 + 0.5, 0, 255).astype(np.uint8)


class Farneback(FlowEstimator):
    """
    Farneback polynomial-expansion flow (``cv2.calcOpticalFlowFarneback``).

    Parameters
    ----------
    pyr_scale, levels, winsize, iterations, poly_n, poly_sigma
        As OpenCV's function.
    warm_start : bool
        Start from the previous call's flow (``OPTFLOW_USE_INITIAL_FLOW``).

    """

    name = 'farneback'
    OPTIONS = {
        'pyr_scale': Option(0.5, float, low=0.1, high=0.9, doc='pyramid scale'),
        'levels': Option(4, int, low=1, high=10, doc='pyramid levels'),
        'winsize': Option(15, int, low=3, high=101, doc='averaging window, px'),
        'iterations': Option(3, int, low=1, high=50, doc='iterations per level'),
        'poly_n': Option(5, int, low=5, high=7, odd=True, doc='polynomial neighbourhood'),
        'poly_sigma': Option(1.1, float, low=0.5, high=3.0, doc='polynomial Gaussian sigma'),
        'warm_start': Option(False, bool, doc="start from the previous frame's flow"),
    }

    def _compute(self, first, second, initial):
        opts = self._options
        flags = 0
        flow = None
        if initial is not None:
            flow = np.nan_to_num(initial, nan=0.0).astype(np.float32)
            flags = cv2.OPTFLOW_USE_INITIAL_FLOW
        return cv2.calcOpticalFlowFarneback(
            _to_uint8(first), _to_uint8(second), flow, opts['pyr_scale'], opts['levels'],
            opts['winsize'], opts['iterations'], opts['poly_n'], opts['poly_sigma'], flags)


class Dis(FlowEstimator):
    """
    Dense Inverse Search flow (``cv2.DISOpticalFlow``).

    Parameters
    ----------
    preset : str
        ``'ultrafast'``, ``'fast'`` or ``'medium'``.
    warm_start : bool
        Give the previous call's flow as the initial flow.

    """

    name = 'dis'
    OPTIONS = {
        'preset': Option('medium', str, choices=('ultrafast', 'fast', 'medium'),
                         doc='OpenCV DIS preset'),
        'warm_start': Option(False, bool, doc="start from the previous frame's flow"),
    }
    _PRESETS = {'ultrafast': cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
                'fast': cv2.DISOPTICAL_FLOW_PRESET_FAST,
                'medium': cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}

    def __init__(self, **options) -> None:
        super().__init__(**options)
        self._dis = cv2.DISOpticalFlow_create(self._PRESETS[self._options['preset']])

    def _compute(self, first, second, initial):
        flow = None
        if initial is not None:
            flow = np.nan_to_num(initial, nan=0.0).astype(np.float32)
        return self._dis.calc(_to_uint8(first), _to_uint8(second), flow)
