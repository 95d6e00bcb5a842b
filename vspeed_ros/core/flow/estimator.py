"""Flow methods by name: ``make_flow_estimator('hs_pyramid', alpha=0.02)``."""

from typing import Any

from vspeed_ros.core.flow.base import FlowEstimator
from vspeed_ros.core.flow.horn_schunck import HornSchunck, HornSchunckPyramid
from vspeed_ros.core.flow.lucas_kanade import LucasKanade, LucasKanadePyramid
from vspeed_ros.core.flow.opencv_methods import Dis, Farneback

_CLASSES: dict[str, type[FlowEstimator]] = {
    cls.name: cls for cls in (HornSchunck, HornSchunckPyramid, LucasKanade,
                              LucasKanadePyramid, Farneback, Dis)}

#: Names accepted by :func:`make_flow_estimator`; ``'hs_pyramid'`` is the default.
FLOW_METHODS = ('hs', 'hs_pyramid', 'lk', 'lk_pyramid', 'farneback', 'dis')


def make_flow_estimator(method: str = 'hs_pyramid', **options: Any) -> FlowEstimator:
    """
    Create a flow estimator by method name.

    Parameters
    ----------
    method : str
        One of :data:`FLOW_METHODS`.
    **options
        Keyword options of the method (see ``<class>.OPTIONS`` and
        docs/motion.md); missing ones take their defaults.

    Returns
    -------
    FlowEstimator
        Ready to use; numba kernels are already compiled.

    Raises
    ------
    ValueError
        On an unknown method, an unknown option or an invalid value.

    """
    cls = _CLASSES.get(method)
    if cls is None:
        raise ValueError(f'unknown flow method {method!r}; expected one of {FLOW_METHODS}')
    return cls(**options)


def method_options(method: str) -> dict[str, Any]:
    """
    Return the default options of a method.

    Parameters
    ----------
    method : str
        One of :data:`FLOW_METHODS`.

    Returns
    -------
    dict
        Option name -> default value.

    Raises
    ------
    ValueError
        On an unknown method.

    """
    cls = _CLASSES.get(method)
    if cls is None:
        raise ValueError(f'unknown flow method {method!r}; expected one of {FLOW_METHODS}')
    return {key: spec.default for key, spec in cls.OPTIONS.items()}
