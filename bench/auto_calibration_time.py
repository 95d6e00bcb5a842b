"""
Benchmark: the wall time of ``calibrate auto`` on 30 s of 640x480 traffic.

    python bench/auto_calibration_time.py [--out DIR] [--seconds S] [--codec MJPG|FFV1]
                                          [--reuse] [--profile N]

Renders the ``highway`` preset (640x480, 30 fps) for ``--seconds`` (default
30) with its traffic repeated every 10 s (its nine vehicles enter again at
t0 + 10 s, t0 + 20 s, ..., so the whole clip has traffic, not 20 s of empty
road), as MJPG (a camera's codec; default) with ``simulate``, then runs

    calibrate auto DIR/video.avi --lane-width 3.5 --seconds S -o DIR/road.yaml

as a child process and prints its wall time, its CPU time (user + system,
from ``resource.getrusage(RUSAGE_CHILDREN)``) and the load average before
and after (the machine may be shared: CPU time is the steadier number).
The target is under a minute for 30 s of traffic. ``--profile N`` then runs
the same calibration in this process under ``cProfile`` and prints the N
functions with the most own time (OpenCV's calls show as built-ins), and
the time of each stage: reading the video, ``observe_traffic`` (tracking,
background models, edges) and ``calibrate_from_traffic`` (distortion,
vanishing points, scale).
"""

import argparse
import cProfile
from dataclasses import replace
import io
import os
from pathlib import Path
import pstats
import resource
import subprocess
import sys
import time

import cv2
from vspeed_ros.cli.simulate import simulate
from vspeed_ros.core.camera.auto_calibration import calibrate_from_traffic, observe_traffic
from vspeed_ros.core.render import load_preset

REPEAT_S = 10.0


def repeated_highway(seconds: float) -> object:
    """
    Return the highway preset lasting ``seconds``, its traffic repeated every 10 s.

    Parameters
    ----------
    seconds : float
        Length of the clip.

    Returns
    -------
    vspeed_ros.core.render.scene.Scene
        The scene.

    """
    scene = load_preset('highway')
    vehicles, next_id = [], max(v.id for v in scene.vehicles) + 1
    shift = 0.0
    while shift < seconds:
        for vehicle in scene.vehicles:
            if shift == 0.0:
                vehicles.append(vehicle)
                continue
            vehicles.append(replace(vehicle, id=next_id, t0=vehicle.t0 + shift))
            next_id += 1
        shift += REPEAT_S
    return scene.with_overrides(frames=int(round(seconds * scene.fps)), vehicles=tuple(vehicles))


def frames_of(path: Path):
    """
    Yield the BGR frames of a video.

    Parameters
    ----------
    path : pathlib.Path
        The video.

    Yields
    ------
    numpy.ndarray
        One frame.

    """
    capture = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            yield frame
    finally:
        capture.release()


def profile(video: Path, seconds: float, top: int) -> None:
    """
    Run the calibration in this process under cProfile and print where time goes.

    Parameters
    ----------
    video : pathlib.Path
        The clip.
    seconds : float
        Footage used.
    top : int
        Functions to print.

    """
    profiler = cProfile.Profile()
    start = time.perf_counter()
    for _ in frames_of(video):
        pass
    read = time.perf_counter() - start
    profiler.enable()
    start = time.perf_counter()
    obs = observe_traffic(frames_of(video), 30.0, max_seconds=seconds, vehicle_regions=False)
    observed = time.perf_counter() - start
    start = time.perf_counter()
    calibrate_from_traffic(obs, {'lane_width_m': 3.5})
    solved = time.perf_counter() - start
    profiler.disable()
    print(f'stages (wall, profiled): reading the video alone {read:.1f} s; observe_traffic '
          f'(reading included) {observed:.1f} s; calibrate_from_traffic {solved:.1f} s')
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats('tottime').print_stats(top)
    print(text.getvalue())


def main() -> int:
    """
    Run the benchmark.

    Returns
    -------
    int
        The exit status of ``calibrate auto``.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip())
    parser.add_argument('--out', type=Path, default=Path('out/auto_time'))
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--codec', choices=['MJPG', 'FFV1'], default='MJPG')
    parser.add_argument('--reuse', action='store_true', help='keep a clip already rendered')
    parser.add_argument('--profile', type=int, default=0, metavar='N',
                        help='then profile in this process; print the N costliest functions')
    args = parser.parse_args()
    video = args.out / 'video.avi'
    if not (args.reuse and video.is_file()):
        scene = repeated_highway(args.seconds)
        print(f'rendering {scene.frames} frames, {len(scene.vehicles)} vehicles', flush=True)
        simulate(scene, args.out, codec=args.codec, progress=False)
    command = ['calibrate', 'auto', str(video), '--lane-width', '3.5', '--seconds',
               f'{args.seconds:g}', '-o', str(args.out / 'road.yaml')]
    print(' '.join(command), flush=True)
    load_before = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_user = after.ru_utime - before.ru_utime
    cpu_sys = after.ru_stime - before.ru_stime
    print(done.stdout.strip())
    if done.returncode:
        print(done.stderr.strip())
    print(f'calibrate auto, {args.seconds:g} s of 640x480 traffic: wall {wall:.1f} s, CPU '
          f'{cpu_user + cpu_sys:.1f} s (user {cpu_user:.1f}, system {cpu_sys:.1f}); load '
          f'average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after; target: '
          f'under 60 s', flush=True)
    if args.profile:
        profile(video, args.seconds, args.profile)
    return done.returncode


if __name__ == '__main__':
    sys.exit(main())
