#!/usr/bin/env python3
"""
Benchmark: cost of the blob step (segmentation + blobs) per frame, evidence against seed.

    python bench/evidence_cost.py [--out DIR] [--frames N] [--repeat R]
                                  [--masks FILE] [--param NAME=VALUE ...] [PRESET ...]

Not a test. For every ``simulate`` preset (default: ``highway``, 640x480,
and ``hd``, 1280x720) renders ``N`` frames into ``DIR/<preset>`` (once; an
existing video is reused), computes the default flow (``FlowStep``) of every
frame once, then times ``BlobStep.process`` on those flows and frames, in
``segmentation.mode: evidence`` (the default) and ``seed`` (the baseline,
timed in the same run), the best of ``R`` passes of a fresh step each (the
first frames of a pass build the models: they are in the mean as they are
in a clip). Prints a Markdown table of ms per frame and frames/s of the
step alone.

``--cpu`` times the CPU of the process instead of the wall clock.
``--param NAME=VALUE`` (repeatable) sets a pipeline parameter of both
modes' blob step, e.g. ``segmentation.evidence.background_width=640``.

``--masks FILE`` writes, per preset and mode, the SHA-1 of every frame's
mask and the blob count to a JSON file, so two checkouts can be compared
bit for bit (``--compare FILE`` prints how many frames differ from such a
file, and the mean share of pixels that differ where they do, from the
masks saved beside it as ``FILE.npz``).
"""

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

import cv2
import numpy as np
from vspeed_ros.core.pipeline.frame_pipeline import BlobStep, FlowStep
import yaml

PRESETS = ('highway', 'hd')


def render(preset: str, out: str, frames: int) -> str:
    """Return the video of a preset, rendering it with ``simulate`` if missing."""
    folder = os.path.join(out, preset)
    video = os.path.join(folder, 'video.avi')
    if not os.path.exists(video):
        subprocess.run(['simulate', preset, '-o', folder, '--frames', str(frames)],
                       check=True, stdout=subprocess.DEVNULL)
    return video


def load(video: str, frames: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Return the frames (from the second) and their default flows."""
    capture = cv2.VideoCapture(video)
    step = FlowStep()
    images, flows = [], []
    while len(images) < frames:
        ok, image = capture.read()
        if not ok:
            break
        flow = step.process(image)
        if flow is not None:
            images.append(image)
            flows.append(flow)
    capture.release()
    return images, flows


def time_mode(mode: str, images: list, flows: list, repeat: int,
              params: dict | None = None, clock=time.perf_counter
              ) -> tuple[float, list[np.ndarray], list[int]]:
    """Return the best mean ms/frame of ``repeat`` passes, the masks and blob counts."""
    best = float('inf')
    masks: list[np.ndarray] = []
    counts: list[int] = []
    for _ in range(repeat):
        step = BlobStep({**(params or {}), 'segmentation.mode': mode})
        masks, counts = [], []
        start = clock()
        for image, flow in zip(images, flows):
            mask, blobs = step.process(flow, 1.0 / 30.0, image)
            masks.append(mask)
            counts.append(len(blobs))
        best = min(best, (clock() - start) / len(flows) * 1e3)
    return best, masks, counts


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('presets', nargs='*', default=list(PRESETS))
    parser.add_argument('--out', default='/tmp/vspeed_evidence_cost')
    parser.add_argument('--frames', type=int, default=100)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--masks', help='write mask hashes (JSON) and masks (.npz) here')
    parser.add_argument('--compare', help='compare the masks with those of --masks FILE')
    parser.add_argument('--cpu', action='store_true',
                        help="time this process's CPU (time.process_time), not the wall "
                        'clock: on a shared machine it moves less with the other jobs')
    parser.add_argument('--param', dest='params', action='append', default=[],
                        metavar='NAME=VALUE', help='pipeline parameter of the blob step '
                        '(repeatable; YAML value)')
    args = parser.parse_args(argv)
    params = {}
    for item in args.params:
        name, sep, value = item.partition('=')
        if not sep or not name:
            parser.error(f'--param {item!r}: expected NAME=VALUE')
        params[name] = yaml.safe_load(value)
    rows, hashes, saved = [], {}, {}
    for preset in args.presets:
        images, flows = load(render(preset, args.out, args.frames), args.frames)
        height, width = images[0].shape[:2]
        clock = time.process_time if args.cpu else time.perf_counter
        seed_ms, _, _ = time_mode('seed', images, flows, args.repeat, params, clock)
        evidence_ms, masks, counts = time_mode('evidence', images, flows, args.repeat, params,
                                               clock)
        rows.append((preset, f'{width}x{height}', len(flows), seed_ms, evidence_ms))
        hashes[preset] = {'sha1': [hashlib.sha1(m.tobytes()).hexdigest() for m in masks],
                          'blobs': counts}
        saved[preset] = np.stack(masks)
    print('| preset | size | frames | seed ms/frame | evidence ms/frame | evidence frames/s '
          '| evidence / seed |')
    print('|---|---|---|---|---|---|---|')
    for preset, size, n, seed_ms, evidence_ms in rows:
        print(f'| {preset} | {size} | {n} | {seed_ms:.1f} | {evidence_ms:.1f} | '
              f'{1e3 / evidence_ms:.0f} | {evidence_ms / seed_ms:.1f}x |')
    if args.masks:
        with open(args.masks, 'w', encoding='utf-8') as stream:
            json.dump(hashes, stream)
        np.savez_compressed(args.masks + '.npz', **saved)
    if args.compare:
        with open(args.compare, encoding='utf-8') as stream:
            other = json.load(stream)
        others = np.load(args.compare + '.npz')
        for preset, table in hashes.items():
            if preset not in other:
                continue
            differ = [i for i, (a, b) in enumerate(zip(table['sha1'], other[preset]['sha1']))
                      if a != b]
            share = [float(np.mean(saved[preset][i] != others[preset][i])) for i in differ]
            print(f'{preset}: {len(differ)} of {len(table["sha1"])} masks differ'
                  + (f' (mean {100 * np.mean(share):.2f} % of their pixels)' if share else '')
                  + f'; blobs {sum(table["blobs"])} vs {sum(other[preset]["blobs"])}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
