"""
Per-pixel scale from image motion to road motion, for a road-unit threshold.

A pixel ``(u, v)`` seen on the plane ``z = h`` maps to the road point
``X(u, v) = (x, y)`` (``mapping.image_to_road``). A small image motion
``V = (du, dv)`` (px/frame) at that pixel is the road motion

    dX = J(u, v) V,    J = [[dx/du, dx/dv], [dy/du, dy/dv]]    (metres/frame)

so the road speed of the pixel is ``|J V| / dt`` (``dt`` the frame interval
in seconds). ``J`` is the ground-sample distance of the camera, anisotropic
under perspective: along the view direction a pixel covers ``1 / sin(pitch)``
times more road than across it, and both grow with the distance. One
threshold on ``|J V|^2 / dt^2`` therefore asks the same road speed of a near
and a far vehicle, where one threshold on ``|V|^2`` asks a far vehicle to
move as many pixels as a near one.

``J`` is computed once per image size by central differences of the mapping
at half-pixel offsets, ``dX/du ~ X(u + 1/2, v) - X(u - 1/2, v)`` (exact to
second order in the step); per frame the road speed is four multiplies and
three additions per pixel. Pixels whose ray misses the plane (above the
horizon) get ``J = 0``: they never move.
"""

from typing import Any

import numpy as np


class RoadScale:
    """
    The image-to-road Jacobian of one image size, and road speeds from flow.

    Parameters
    ----------
    jacobian : numpy.ndarray
        ``(4, H, W)`` float32 ``dx/du, dx/dv, dy/du, dy/dv`` in metres per
        pixel; zero where the pixel does not see the plane.

    Raises
    ------
    ValueError
        On a malformed or non-finite array.

    """

    def __init__(self, jacobian: np.ndarray) -> None:
        jacobian = np.asarray(jacobian)
        if jacobian.ndim != 3 or jacobian.shape[0] != 4 or 0 in jacobian.shape:
            raise ValueError(f'jacobian: expected shape (4, H, W), got {jacobian.shape}')
        if not np.isfinite(jacobian).all():
            raise ValueError('jacobian: contains NaN or infinite values')
        self.jacobian = np.ascontiguousarray(jacobian, dtype=np.float32)

    @classmethod
    def from_mapping(cls, mapping: Any, width: int, height: int,
                     plane_height: float = 0.0) -> 'RoadScale':
        """
        Compute the Jacobian of a calibration's mapping at every pixel.

        Parameters
        ----------
        mapping : object
            Anything with ``image_to_road(u, v, height=0.0) -> (x, y)``, NaN
            where the ray misses the plane.
        width, height : int
            Image size in pixels.
        plane_height : float
            Height ``h`` of the plane above the road, metres (the vehicles'
            measured point, ``tracking.point_height_m``). A mapping that only
            knows the road plane (a homography) is used at ``h = 0``.

        Returns
        -------
        RoadScale
            The scale of that image size.

        Raises
        ------
        ValueError
            On a non-positive image size or a plane height that is not finite.

        """
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f'image size must be positive, got {width}x{height}')
        if not np.isfinite(plane_height):
            raise ValueError(f'plane_height must be finite, got {plane_height}')
        u, v = np.meshgrid(np.arange(int(width), dtype=np.float64),
                           np.arange(int(height), dtype=np.float64))

        def road(du: float, dv: float) -> tuple[np.ndarray, np.ndarray]:
            try:
                x, y = mapping.image_to_road(u + du, v + dv, height=plane_height)
            except ValueError:
                # A plane homography maps z = 0 only.
                x, y = mapping.image_to_road(u + du, v + dv, height=0.0)
            return np.asarray(x, np.float64), np.asarray(y, np.float64)

        # Central differences over one pixel: J[:, 0] = X(u + 1/2) - X(u - 1/2).
        x_right, y_right = road(0.5, 0.0)
        x_left, y_left = road(-0.5, 0.0)
        x_down, y_down = road(0.0, 0.5)
        x_up, y_up = road(0.0, -0.5)
        jacobian = np.stack([x_right - x_left, x_down - x_up, y_right - y_left, y_down - y_up])
        # Above the horizon (NaN) a pixel does not see the road: no motion.
        jacobian[:, ~np.isfinite(jacobian).all(axis=0)] = 0.0
        return cls(jacobian)

    @property
    def shape(self) -> tuple[int, int]:
        """
        Return the image size this scale is for.

        Returns
        -------
        tuple of int
            ``(H, W)``.

        """
        return self.jacobian.shape[1], self.jacobian.shape[2]

    def ground_sample_distance(self) -> np.ndarray:
        """
        Return the isotropic ground-sample distance, ``sqrt(|det J|)``.

        Returns
        -------
        numpy.ndarray
            ``(H, W)`` float32 metres per pixel (the side of the square of
            road one pixel covers); 0 above the horizon.

        """
        j = self.jacobian
        return np.sqrt(np.abs(j[0] * j[3] - j[1] * j[2]))

    def speed_squared(self, flow: np.ndarray, dt: float) -> np.ndarray:
        """
        Return the squared road speed of every pixel's image motion.

        Parameters
        ----------
        flow : numpy.ndarray
            ``(H, W, 2)`` flow in px/frame (NaN: invalid, returned as 0).
        dt : float
            Time between the two frames of the flow, seconds, > 0.

        Returns
        -------
        numpy.ndarray
            ``(H, W)`` float32 ``|J V|^2 / dt^2`` in (m/s)^2.

        Raises
        ------
        ValueError
            On a flow of another size or a ``dt`` that is not positive and
            finite.

        """
        if not isinstance(flow, np.ndarray) or flow.shape != (*self.shape, 2):
            raise ValueError(f'flow: expected shape {(*self.shape, 2)} for this road scale, '
                             f'got {getattr(flow, "shape", None)}')
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt: the frame interval must be positive and finite, got {dt}')
        du = flow[:, :, 0].astype(np.float32, copy=False)
        dv = flow[:, :, 1].astype(np.float32, copy=False)
        j = self.jacobian
        # dX = J V, in metres per frame; speed^2 = |dX|^2 / dt^2.
        dx = j[0] * du + j[1] * dv
        dy = j[2] * du + j[3] * dv
        speed2 = dx * dx
        speed2 += dy * dy
        speed2 *= np.float32(1.0 / (dt * dt))
        return np.nan_to_num(speed2, copy=False, nan=0.0, posinf=0.0)
