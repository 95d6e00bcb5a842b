"""
Benchmark: rendering speed of every simulate preset (frames per second).

    python bench/render.py [--frames N] [PRESET ...]

Renders the first N frames (default 90) of each preset with its truth, as
``simulate`` does (no video writing), and prints one row per preset:
resolution, supersampling, scene set-up time (road maps) and frames/s. The
target is at least 30 frames/s at 640x480.
"""

import argparse
import sys
import time

from vspeed_ros.core.render import load_preset, render_scene

DEFAULT_PRESETS = ('replica_single', 'replica_pair', 'demo', 'highway', 'urban', 'hd')


def main() -> int:
    """
    Run the benchmark.

    Returns
    -------
    int
        Exit status 0.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip())
    parser.add_argument('presets', nargs='*', default=DEFAULT_PRESETS)
    parser.add_argument('--frames', type=int, default=90, help='frames per preset')
    args = parser.parse_args()
    print(f'{"preset":16} {"size":>10} {"S":>2} {"setup s":>8} {"frames/s":>9}')
    for name in args.presets:
        scene = load_preset(name)
        count = min(args.frames, scene.frames)
        start = time.perf_counter()
        frames = render_scene(scene, count)
        setup = time.perf_counter() - start
        start = time.perf_counter()
        for _ in frames:
            pass
        rate = count / (time.perf_counter() - start)
        print(f'{name:16} {scene.width:>4}x{scene.height:<5} {scene.supersample:>2} '
              f'{setup:8.2f} {rate:9.1f}')
        sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
