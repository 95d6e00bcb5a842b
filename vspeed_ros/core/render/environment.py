"""
Disturbances of a real camera's scene: sky, clouds, vegetation, cloud shadow.

Built once per scene on the supersampled canvas (see :mod:`.rasterize`):

* Sky: every canvas ray that meets neither the road plane nor a tree line
  sees the sky, coloured by the ray's elevation ``e`` from ``sky.horizon``
  to ``sky.zenith`` (``f = clip(e / gradient_deg, 0, 1)``): flat, no texture.
* Bushes: leafy texture (three octaves of smooth noise, dark gaps) painted
  into the road texture over the verge band of each side, where a clump
  noise exceeds its ``1 - cover`` quantile.
* Tree line: a vertical foliage wall on the plane ``y = tree_line_y`` with
  an uneven top (crowns), hit by the ray where it is nearer than the ground,
  fogged like distant ground.

Per frame:

* Sway: the foliage (bushes and trees) is redrawn from the still image
  through ``cv2.remap`` with the displacement ``A sin(2 pi f t + phi(p))
  (cos th(p), sin th(p))``, the foliage cover moved the same way, over the
  bare image (what is behind the foliage): the road and the verge away from
  the foliage keep their exact bytes.
* Clouds: soft Gaussian puffs in image coordinates drifting sideways,
  blended over the sky pixels.

These moving layers are drawn at image resolution (the area average of the
canvas layers) and the vehicles composited over them by their coverage, so
a frame costs little more than one of a plain scene.
* Cloud shadow: a soft disc on the road plane, evaluated on a coarse image
  grid (the ground point behind each pixel) and applied as a gain to the
  final image, shifted with the camera shake.
"""

import math

import cv2
import numpy as np

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.render.scene import (
    CloudShadowSpec, RoadSpec, Scene, SkySpec, tree_line_y, vegetation_band, VegetationSpec)
from vspeed_ros.core.render.textures import _smooth_noise, texel_coordinates

#: Step of the coarse grids (image pixels) of the cloud field and the cloud shadow.
_GRID_PX = 4
#: Texel of the tree-line texture, metres (at least the road's).
_WALL_TEXEL_M = 0.04


def foliage_texture(rng: np.random.Generator, shape: tuple, color: tuple,
                    texel: float) -> np.ndarray:
    """
    Leafy texture: three octaves of smooth noise and dark gaps between leaves.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    shape : tuple of int
        ``(rows, cols)``.
    color : tuple of int
        Mean BGR colour.
    texel : float
        Metres per texel (leaves are about 0.15 m, clumps 0.6 m, crowns 2 m).

    Returns
    -------
    numpy.ndarray
        ``(rows, cols, 3)`` float32 BGR.

    """
    def cell(metres: float) -> int:
        return max(1, int(round(metres / texel)))
    leaves = _smooth_noise(rng, shape, cell(0.15))
    clumps = _smooth_noise(rng, shape, cell(0.6))
    crowns = _smooth_noise(rng, shape, cell(2.0))
    light = 1.0 + 0.45 * leaves + 0.3 * clumps + 0.15 * crowns
    light = np.where(leaves < -0.9, 0.35, light).astype(np.float32)
    return np.asarray(color, dtype=np.float32)[None, None, :] * light[:, :, None]


def vegetation_texture(road: RoadSpec, vegetation: VegetationSpec, texture: np.ndarray,
                       seed: int) -> tuple:
    """
    Paint bushes into a copy of the road texture.

    Parameters
    ----------
    road : RoadSpec
        The road.
    vegetation : VegetationSpec
        The vegetation.
    texture : numpy.ndarray
        Road texture (:func:`~.textures.road_texture`).
    seed : int
        Scene seed.

    Returns
    -------
    tuple of numpy.ndarray
        ``(texture, mask)``: the texture with bushes (uint8) and the bush
        mask (uint8, 255 on foliage) on the texture grid.

    """
    rng = np.random.default_rng([seed, 0xB054])
    out = texture.copy()
    mask = np.zeros(texture.shape[:2], dtype=np.uint8)
    half = road.half_width_total
    y = -half + (np.arange(texture.shape[0]) + 0.5) * road.texel
    for side in vegetation.sides:
        lo, hi = vegetation_band(road, vegetation, side)
        rows = np.nonzero((y >= lo) & (y <= hi))[0]
        if rows.size == 0 or vegetation.cover <= 0.0:
            continue
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        shape = (r1 - r0, texture.shape[1])
        clumps = _smooth_noise(rng, shape, max(2, int(round(1.5 / road.texel))))
        threshold = np.quantile(clumps, 1.0 - vegetation.cover) if vegetation.cover < 1.0 \
            else -np.inf
        on = clumps > threshold
        leaves = foliage_texture(rng, shape, vegetation.color, road.texel)
        band = out[r0:r1].astype(np.float32)
        band[on] = leaves[on]
        out[r0:r1] = np.clip(band + 0.5, 0, 255).astype(np.uint8)
        mask[r0:r1][on] = 255
    return out, mask


def _reflect(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """
    Mirror coordinates into ``[lo, hi]`` (the road continues mirrored).

    Parameters
    ----------
    x : numpy.ndarray
        Coordinates.
    lo, hi : float
        The interval.

    Returns
    -------
    numpy.ndarray
        Mirrored coordinates.

    """
    length = hi - lo
    m = np.mod(x - lo, 2.0 * length)
    return lo + np.where(m > length, 2.0 * length - m, m)


class Environment:
    """
    The static scene layers of a disturbed scene and their per-frame motion.

    Parameters
    ----------
    scene : Scene
        The scene.
    camera : CameraModel
        Its camera.
    texture : numpy.ndarray
        The road texture.
    supersample : int
        Canvas scale ``S``.

    Attributes
    ----------
    background : numpy.ndarray
        ``(S H, S W, 3)`` uint8 still canvas (sky, road, foliage).
    background_image : numpy.ndarray
        ``(H, W, 3)`` uint8: its area average, the still image.
    foliage_image, sky_image : numpy.ndarray
        ``(H, W)`` float32 share of each pixel covered by foliage, by sky.
    dynamic : bool
        True when something moves (clouds, sway or a cloud shadow).

    """

    def __init__(self, scene: Scene, camera: CameraModel, texture: np.ndarray,
                 supersample: int) -> None:
        self.scene = scene
        self.S = S = supersample
        self.sky: SkySpec = scene.sky
        self.vegetation: VegetationSpec = scene.vegetation
        self.cloud_shadow: CloudShadowSpec = scene.cloud_shadow
        road = scene.road
        width, height = camera.width * S, camera.height * S
        u = ((np.arange(width) + 0.5) / S - 0.5)[None, :]
        v = ((np.arange(height) + 0.5) / S - 0.5)[:, None]
        u, v = np.broadcast_arrays(u, v)
        xn, yn = camera.undistort_normalized(u, v)
        Rt, C = camera.R.T, camera.camera_center
        dx = Rt[0, 0] * xn + Rt[0, 1] * yn + Rt[0, 2]
        dy = Rt[1, 0] * xn + Rt[1, 1] * yn + Rt[1, 2]
        dz = Rt[2, 0] * xn + Rt[2, 1] * yn + Rt[2, 2]
        del xn, yn
        with np.errstate(divide='ignore', invalid='ignore'):
            s_ground = np.where(dz < 0.0, -C[2] / dz, np.inf)
        ground = np.isfinite(s_ground)
        gx = np.where(ground, C[0] + s_ground * dx, road.x_range[0])
        gy = np.where(ground, C[1] + s_ground * dy, 0.0)
        # Sky: horizon -> zenith with the ray's elevation.
        norm = np.sqrt(dx * dx + dy * dy + dz * dz)
        elevation = np.degrees(np.arcsin(np.clip(dz / norm, -1.0, 1.0)))
        horizon = np.asarray(self.sky.horizon, dtype=np.float32)
        zenith = horizon if self.sky.zenith is None \
            else np.asarray(self.sky.zenith, dtype=np.float32)
        f = np.clip(elevation / self.sky.gradient_deg, 0.0, 1.0).astype(np.float32)
        sky_rgb = horizon[None, None, :] * (1.0 - f[:, :, None]) + zenith * f[:, :, None]
        del f, elevation
        # Ground: the road texture (bare and with bushes), fogged into the horizon.
        distance = np.sqrt((gx - C[0]) ** 2 + (gy - C[1]) ** 2 + C[2] ** 2)
        fog = np.where(ground, 1.0 - np.exp(-distance / (40.0 * C[2])), 1.0)
        fog = fog.astype(np.float32)[:, :, None]
        col, row = texel_coordinates(road, gx, gy)
        veg = self.vegetation
        bush_texture, bush_mask = (vegetation_texture(road, veg, texture, scene.seed)
                                   if veg.sides else (texture, None))

        def ground_rgb(tex: np.ndarray) -> np.ndarray:
            image = cv2.remap(tex, col, row, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REFLECT_101).astype(np.float32)
            return image * (1.0 - fog) + horizon * fog

        bare = np.where(ground[:, :, None], ground_rgb(texture), sky_rgb)
        full = bare
        if bush_mask is not None:
            full = np.where(ground[:, :, None], ground_rgb(bush_texture), sky_rgb)
        foliage = np.zeros((height, width), dtype=np.float32)
        if bush_mask is not None:
            foliage = cv2.remap(bush_mask, col, row, cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REFLECT_101).astype(np.float32) / 255.0
            foliage *= ground
        del distance
        # Tree lines: walls of foliage at y = tree_line_y, nearer than the ground.
        sky = ~ground
        if veg.sides and veg.height_m > 0.0:
            rng = np.random.default_rng([scene.seed, 0x7EE5])
            x_lo, x_hi = road.x_range
            wall_texel = max(road.texel, _WALL_TEXEL_M)
            cols = int(math.ceil((x_hi - x_lo) / wall_texel))
            rows = max(2, int(math.ceil(veg.height_m / wall_texel)))
            nearest = np.full((height, width), np.inf)
            for side in veg.sides:
                y_wall = tree_line_y(road, veg, side)
                with np.errstate(divide='ignore', invalid='ignore'):
                    s_wall = (y_wall - C[1]) / dy
                s_wall = np.where(np.isfinite(s_wall) & (s_wall > 0.0), s_wall, np.inf)
                px = C[0] + s_wall * dx
                pz = C[2] + s_wall * dz
                # Crowns: the top varies between 70 and 100 % of the height.
                knots = np.arange(x_lo, x_hi + 3.0, 3.0)
                crowns = np.clip(0.5 + 0.35 * rng.standard_normal(knots.size), 0.0, 1.0)
                fine = np.linspace(x_lo, x_hi, max(2, int((x_hi - x_lo) / 0.25)))
                tops = np.interp(fine, knots, crowns)
                tops = np.convolve(tops, np.ones(5) / 5.0, mode='same')
                px = np.where(np.isfinite(px), px, x_lo)
                crown = np.interp(_reflect(px, x_lo, x_hi), fine, tops)
                top = veg.height_m * (0.7 + 0.3 * crown)
                with np.errstate(invalid='ignore'):
                    hit = (np.isfinite(s_wall) & (pz >= 0.0) & (pz <= top)
                           & (s_wall < s_ground) & (s_wall < nearest))
                if not hit.any():
                    continue
                nearest = np.where(hit, s_wall, nearest)
                leaves = foliage_texture(rng, (rows, cols), veg.color, wall_texel)
                leaves = np.clip(leaves + 0.5, 0, 255).astype(np.uint8)
                wcol = ((np.where(hit, px, x_lo) - x_lo) / wall_texel - 0.5).astype(np.float32)
                wrow = np.clip((veg.height_m - np.where(hit, pz, 0.0)) / wall_texel - 0.5,
                               0.0, rows - 1.0).astype(np.float32)
                wall = cv2.remap(leaves, wcol, wrow, cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REFLECT_101).astype(np.float32)
                wall_distance = s_wall * norm
                wfog = (1.0 - np.exp(-np.where(hit, wall_distance, 0.0) / (40.0 * C[2])))
                wfog = wfog.astype(np.float32)[:, :, None]
                wall = wall * (1.0 - wfog) + horizon * wfog
                full = np.where(hit[:, :, None], wall, full)
                foliage[hit] = 1.0
                sky &= ~hit
        self.background = np.clip(full + 0.5, 0, 255).astype(np.uint8)
        bare_u8 = np.clip(bare + 0.5, 0, 255).astype(np.uint8)
        del full, bare, sky_rgb, dx, dy, dz, norm, gx, gy, s_ground
        # The moving layers are drawn at image resolution (the canvas is only
        # for the vehicles): the area average of each canvas layer.
        size = (scene.width, scene.height)
        self.background_image = cv2.resize(self.background, size, interpolation=cv2.INTER_AREA)
        self.foliage_image = cv2.resize(foliage, size, interpolation=cv2.INTER_AREA)
        self.sky_image = cv2.resize(sky.astype(np.float32), size, interpolation=cv2.INTER_AREA)
        self._sway = self._prepare_sway(
            self.foliage_image,
            cv2.resize(bare_u8, size, interpolation=cv2.INTER_AREA)) if veg.swaying else None
        self._clouds = self._prepare_clouds(self.sky_image) if self.sky.clouds > 0 else None
        self._shadow = self._prepare_shadow(camera) if self.cloud_shadow.strength > 0.0 \
            else None
        self.dynamic = any(x is not None for x in (self._sway, self._clouds, self._shadow))

    # ----------------------------------------------------------------- set-up
    @staticmethod
    def _box(mask: np.ndarray, margin: int) -> tuple | None:
        """
        Bounding box of a mask, grown by ``margin``.

        Parameters
        ----------
        mask : numpy.ndarray
            ``(H, W)`` image mask (non-zero inside).
        margin : int
            Pixels added on every side.

        Returns
        -------
        tuple of int or None
            ``(x0, y0, x1, y1)``; None for an empty mask.

        """
        x, y, w, h = cv2.boundingRect((mask > 0).astype(np.uint8))
        if w == 0 or h == 0:
            return None
        H, W = mask.shape
        return max(0, x - margin), max(0, y - margin), min(W, x + w + margin), \
            min(H, y + h + margin)

    def _prepare_sway(self, foliage: np.ndarray, bare: np.ndarray) -> dict | None:
        """
        Crop the foliage and build the sway's phase and direction fields.

        Parameters
        ----------
        foliage : numpy.ndarray
            ``(H, W)`` float32 foliage cover of each image pixel, 0..1.
        bare : numpy.ndarray
            The image without foliage (uint8).

        Returns
        -------
        dict or None
            The crop and fields; None without visible foliage.

        """
        veg = self.vegetation
        amplitude = veg.sway_px
        region = self._box(foliage, int(math.ceil(amplitude)) + 2)
        if region is None:
            return None
        x0, y0, x1, y1 = region
        h, w = y1 - y0, x1 - x0
        gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        # Phase and direction at knots every sway_scale_px pixels.
        step = veg.sway_scale_px
        kw, kh = max(2, int(math.ceil(w / step)) + 1), max(2, int(math.ceil(h / step)) + 1)
        rng = np.random.default_rng([self.scene.seed, 0x5A1])
        phase = rng.uniform(0.0, 2.0 * np.pi, (kh, kw)).astype(np.float32)
        theta = (0.35 * rng.standard_normal((kh, kw))).astype(np.float32)
        return {'region': region, 'gx': gx, 'gy': gy, 'size': (w, h),
                'still': self.background_image[y0:y1, x0:x1].copy(),
                'bare': bare[y0:y1, x0:x1].copy(), 'mask': foliage[y0:y1, x0:x1].copy(),
                'phase': phase, 'ax': (amplitude * np.cos(theta)).astype(np.float32),
                'ay': (amplitude * np.sin(theta)).astype(np.float32)}

    def _prepare_clouds(self, sky: np.ndarray) -> dict | None:
        """
        Place the clouds over the sky.

        Parameters
        ----------
        sky : numpy.ndarray
            ``(H, W)`` float32 share of each image pixel that sees the sky.

        Returns
        -------
        dict or None
            The sky crop, its coarse grid and the puffs; None without sky.

        """
        spec = self.sky
        region = self._box(sky, 0)
        if region is None:
            return None
        x0, y0, x1, y1 = region
        h, w = y1 - y0, x1 - x0
        step = _GRID_PX
        gw, gh = max(2, -(-w // step)), max(2, -(-h // step))
        # Coarse cell centres in image coordinates.
        gu = x0 + (np.arange(gw) + 0.5) * step - 0.5
        gv = y0 + (np.arange(gh) + 0.5) * step - 0.5
        rng = np.random.default_rng([self.scene.seed, 0xC10D])
        size = spec.cloud_size_px
        width_px = self.scene.width
        margin = 4.0 * size
        puffs = []
        for _ in range(spec.clouds):
            u_c = rng.uniform(-margin, width_px + margin)
            v_c = rng.uniform(y0, max(y0 + 1.0, y1 - 0.5 * size))
            for _ in range(4):
                sigma = size * rng.uniform(0.5, 1.0)
                puffs.append((u_c + 1.2 * size * rng.standard_normal(),
                              v_c + 0.3 * size * rng.standard_normal(),
                              1.6 * sigma, 0.6 * sigma))
        color = np.empty((h, w, 3), dtype=np.uint8)
        color[:] = np.asarray(spec.cloud_color, dtype=np.uint8)
        return {'region': region, 'size': (w, h), 'coarse': (gw * step, gh * step),
                'gu': gu[None, :], 'gv': gv[:, None],
                'puffs': np.array(puffs, dtype=np.float64), 'span': width_px + 2.0 * margin,
                'margin': margin, 'sky': sky[y0:y1, x0:x1].copy(), 'color': color}

    def _prepare_shadow(self, camera: CameraModel) -> dict:
        """
        Map a coarse image grid to the road for the cloud shadow.

        Parameters
        ----------
        camera : CameraModel
            The camera.

        Returns
        -------
        dict
            Road ``x``, ``y`` of the grid nodes (NaN above the horizon).

        """
        gw = self.scene.width // _GRID_PX + 2
        gh = self.scene.height // _GRID_PX + 2
        u, v = np.meshgrid(np.arange(gw) * float(_GRID_PX), np.arange(gh) * float(_GRID_PX))
        x, y = camera.image_to_road(u, v)
        return {'x': x, 'y': y}

    # -------------------------------------------------------------- per frame
    def sway_displacement(self, t: float) -> tuple | None:
        """
        Displacement of the foliage at time ``t`` over the foliage crop.

        Parameters
        ----------
        t : float
            Time in seconds.

        Returns
        -------
        tuple or None
            ``(dx, dy, region)``: float32 displacements in image pixels over
            the crop ``region = (x0, y0, x1, y1)``; None without sway.

        """
        sway = self._sway
        if sway is None:
            return None
        s = np.sin(2.0 * np.pi * self.vegetation.sway_hz * t + sway['phase'])
        dx = cv2.resize(sway['ax'] * s, sway['size'], interpolation=cv2.INTER_LINEAR)
        dy = cv2.resize(sway['ay'] * s, sway['size'], interpolation=cv2.INTER_LINEAR)
        return dx, dy, sway['region']

    def apply_image(self, image: np.ndarray, t: float) -> None:
        """
        Draw the swaying foliage and the clouds into a copy of the still image.

        Parameters
        ----------
        image : numpy.ndarray
            ``(H, W, 3)`` uint8, a copy of :attr:`background_image`, changed
            in place.
        t : float
            Time in seconds.

        """
        moved = self.sway_displacement(t)
        if moved is not None:
            sway = self._sway
            dx, dy, (x0, y0, x1, y1) = moved
            # out(p) = still(p - d): the foliage moves by +d.
            map_x = cv2.subtract(sway['gx'], dx)
            map_y = cv2.subtract(sway['gy'], dy)
            leaves = cv2.remap(sway['still'], map_x, map_y, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
            cover = cv2.remap(sway['mask'], map_x, map_y, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
            out = cv2.blendLinear(sway['bare'], leaves, 1.0 - cover, cover)
            target = image[y0:y1, x0:x1]
            np.copyto(target, out, where=((cover > 0.0) | (sway['mask'] > 0.0))[:, :, None])
        clouds = self._clouds
        if clouds is not None:
            x0, y0, x1, y1 = clouds['region']
            alpha = cv2.resize(self.cloud_alpha(t), clouds['coarse'],
                               interpolation=cv2.INTER_LINEAR)
            weight = cv2.multiply(alpha[:y1 - y0, :x1 - x0], clouds['sky'])
            target = image[y0:y1, x0:x1]
            target[:] = cv2.blendLinear(target, clouds['color'], 1.0 - weight, weight)

    def cloud_alpha(self, t: float) -> np.ndarray:
        """
        Cloud opacity on the coarse grid of the sky crop at time ``t``.

        Parameters
        ----------
        t : float
            Time in seconds.

        Returns
        -------
        numpy.ndarray
            float32 opacity, 0..``cloud_opacity``.

        """
        clouds = self._clouds
        puffs = clouds['puffs']
        u = np.mod(puffs[:, 0] + clouds['margin'] + self.sky.cloud_speed_px_s * t,
                   clouds['span']) - clouds['margin']
        density = np.zeros((clouds['gv'].shape[0], clouds['gu'].shape[1]))
        for (uc, (_, vc, sx, sy)) in zip(u, puffs):
            density += (np.exp(-0.5 * ((clouds['gu'] - uc) / sx) ** 2)
                        * np.exp(-0.5 * ((clouds['gv'] - vc) / sy) ** 2))
        return (self.sky.cloud_opacity * (1.0 - np.exp(-1.5 * density))).astype(np.float32)

    def shadow_gain(self, t: float, shake: tuple) -> np.ndarray | None:
        """
        Light gain of the cloud shadow over the image at time ``t``.

        Parameters
        ----------
        t : float
            Time in seconds.
        shake : tuple of float
            Image translation ``(du, dv)`` of the frame.

        Returns
        -------
        numpy.ndarray or None
            ``(H, W)`` float32 gain in ``[1 - strength, 1]``; None without a
            cloud shadow.

        """
        if self._shadow is None:
            return None
        spec = self.cloud_shadow
        cx = spec.start[0] + spec.velocity[0] * t
        cy = spec.start[1] + spec.velocity[1] * t
        with np.errstate(invalid='ignore'):
            d = np.hypot(self._shadow['x'] - cx, self._shadow['y'] - cy)
        inner = spec.radius_m * (1.0 - spec.softness)
        edge = max(spec.radius_m - inner, 1e-9)
        z = np.clip((spec.radius_m - np.nan_to_num(d, nan=np.inf)) / edge, 0.0, 1.0)
        cover = z * z * (3.0 - 2.0 * z)
        gain = (1.0 - spec.strength * cover).astype(np.float32)
        du, dv = shake
        k = float(_GRID_PX)
        # dst(u, v) = gain((u - du) / k, (v - dv) / k): the shadow moves with the image.
        warp = np.array([[1.0 / k, 0.0, -du / k], [0.0, 1.0 / k, -dv / k]])
        return cv2.warpAffine(gain, warp, (self.scene.width, self.scene.height),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REPLICATE)
