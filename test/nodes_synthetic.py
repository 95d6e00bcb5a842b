"""
A synthetic road for the node tests: two textured boxes sliding over a textured background.

Box A moves right by 3 px per frame, box B left by 2 px per frame, on
separate rows, so at ``FPS`` frames per second their exact speeds are
``3 * FPS`` and ``2 * FPS`` px/s (no calibration: image space). Shifts are
whole pixels, so every frame is exact.
"""

from pathlib import Path

import cv2
import numpy as np

WIDTH, HEIGHT, FPS, FRAMES = 160, 120, 25.0, 40
#: The dissertation's method (config/vspeed_seed.yaml): the boxes are in view,
#: textured like the road, from the first of only 40 frames, which the default
#: motion evidence's background model takes for the road (a finding, docs/accuracy.md
#: "Real footage"); these tests are of the nodes' plumbing and exact speeds.
SEED = {'segmentation.mode': 'seed', 'tracking.confirm_whole': False,
        'tracking.confirm_travel': 0.0}
#: ``SEED`` as ``--ros-args -p`` arguments.
SEED_ARGS = [arg for name, value in SEED.items() for arg in ('-p', f'{name}:={value}')]
#: (first x, px per frame, top row, height, width) of each box.
BOXES = ((5, 3, 15, 25, 30), (125, -2, 70, 30, 30))
#: Exact speeds in px/s, fastest first.
SPEEDS_PX_S = (3 * FPS, 2 * FPS)


def _texture(rng: np.random.Generator, height: int, width: int, sigma: float) -> np.ndarray:
    """Return smooth random uint8 texture."""
    noise = (rng.random((height, width)) * 255).astype(np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), sigma)


def frames(count: int = FRAMES, seed: int = 1) -> list[np.ndarray]:
    """
    Render the frames.

    Parameters
    ----------
    count : int
        Number of frames.
    seed : int
        Texture seed.

    Returns
    -------
    list of numpy.ndarray
        ``(HEIGHT, WIDTH)`` uint8 mono frames.

    """
    rng = np.random.default_rng(seed)
    background = _texture(rng, HEIGHT, WIDTH, 1.5)
    textures = [_texture(rng, h, w, 1.0) for _, _, _, h, w in BOXES]
    images = []
    for k in range(count):
        image = background.copy()
        for (x0, step, top, h, w), texture in zip(BOXES, textures):
            x = x0 + step * k
            image[top:top + h, x:x + w] = texture
        images.append(image)
    return images


def write_frames(folder: Path, count: int = FRAMES) -> Path:
    """
    Write the frames as lossless PNG files ``000.png``, ``001.png``...

    Parameters
    ----------
    folder : pathlib.Path
        Created if missing.
    count : int
        Number of frames.

    Returns
    -------
    pathlib.Path
        The folder.

    """
    folder.mkdir(parents=True, exist_ok=True)
    for k, image in enumerate(frames(count)):
        cv2.imwrite(str(folder / f'{k:03d}.png'), image)
    return folder
