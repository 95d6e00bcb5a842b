"""
Benchmark: the focal length and pose solved from ground points alone, on the rendered cameras.

    python bench/self_calibration.py [--draws N] [--points N] [--noise PX] [PRESET ...]

For every preset (default: the traffic scenes) the scene's camera without
its lens distortion gives 16 exact ground points (the ``simulate``
calibration's); :func:`vspeed_ros.core.camera.self_calibration.self_calibrate`
solves the camera from all of them (exact) and from ``--draws`` random
subsets of ``--points`` points with Gaussian pixel noise of ``--noise`` px.
Printed per scene: the true focal length, pitch and height; the exact
solution's focal-length and rotation errors; for the noisy draws the median,
95th percentile and worst focal-length error, the median printed
uncertainty and the worst pitch error.
"""

import argparse
import math

import cv2
import numpy as np
from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.camera.self_calibration import camera_geometry, self_calibrate
from vspeed_ros.core.render import load_preset
from vspeed_ros.core.render.calibration_files import ground_points
from vspeed_ros.core.render.render import scene_camera

PRESETS = ('highway', 'urban', 'hd', 'demo', 'robust_highway', 'robust_urban',
           'robust_shake', 'replica_single')


def rotation_error_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    """
    Return the angle of the rotation between two orientations.

    Parameters
    ----------
    R, R_true : numpy.ndarray
        Rotations.

    Returns
    -------
    float
        Degrees.

    """
    return math.degrees(float(np.linalg.norm(cv2.Rodrigues(R @ R_true.T)[0])))


def run(name: str, draws: int, count: int, noise: float, rng: np.random.Generator) -> str:
    """
    Measure one preset.

    Parameters
    ----------
    name : str
        Preset.
    draws, count : int
        Noisy draws and points per draw.
    noise : float
        Pixel noise, standard deviation.
    rng : numpy.random.Generator
        Random numbers.

    Returns
    -------
    str
        One table row.

    """
    scene = load_preset(name)
    camera = scene_camera(scene)
    camera = CameraModel(camera.K, None, camera.R, camera.t, camera.width, camera.height)
    points = ground_points(scene, camera, count=16)
    pixels = np.array([p['pixel'] for p in points])
    world = np.array([p['world'] for p in points])
    f = camera.K[0, 0]
    truth = camera_geometry(camera.K, camera.R, camera.t)
    exact = self_calibrate(pixels, world, camera.width, camera.height)
    errors, sigmas, pitches, unobservable = [], [], [], 0
    for _ in range(draws):
        pick = rng.choice(len(pixels), count, replace=False)
        fit = self_calibrate(pixels[pick] + rng.normal(0.0, noise, (count, 2)), world[pick],
                             camera.width, camera.height, noise_px=noise)
        if not fit.observable:
            unobservable += 1
            continue
        errors.append(abs(fit.focal_px / f - 1.0) * 100.0)
        sigmas.append(fit.focal_sigma_px / f * 100.0)
        found = camera_geometry(fit.camera_matrix, fit.rotation, fit.translation)
        pitches.append(abs(found.pitch_deg - truth.pitch_deg))
    e = np.array(errors) if errors else np.array([math.nan])
    return (f'{name:<15} {f:7.1f} {truth.pitch_deg:6.1f} {truth.height_m:6.2f} '
            f'{abs(exact.focal_px / f - 1.0) * 100:9.1e} '
            f'{rotation_error_deg(exact.rotation, camera.R):9.1e} '
            f'{np.median(e):6.2f} {np.percentile(e, 95):6.2f} {e.max():6.2f} '
            f'{np.median(sigmas) if sigmas else math.nan:6.2f} '
            f'{max(pitches) if pitches else math.nan:7.3f} {unobservable:5d}')


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('presets', nargs='*', default=list(PRESETS))
    parser.add_argument('--draws', type=int, default=100, help='noisy draws per scene')
    parser.add_argument('--points', type=int, default=6, help='points per draw')
    parser.add_argument('--noise', type=float, default=0.5, help='pixel noise (px)')
    args = parser.parse_args()
    rng = np.random.default_rng(14)
    print(f'{args.points} points, {args.noise} px noise, {args.draws} draws; errors in %')
    print(f'{"scene":<15} {"f px":>7} {"pitch":>6} {"H m":>6} {"exact f":>9} {"exact R":>9} '
          f'{"med":>6} {"p95":>6} {"max":>6} {"sigma":>6} {"pitch":>7} {"unobs":>5}')
    for name in args.presets:
        print(run(name, args.draws, args.points, args.noise, rng), flush=True)


if __name__ == '__main__':
    main()
