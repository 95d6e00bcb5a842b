"""
Benchmark: several segmentation / tracking settings on one flow pass per scene.

    python bench/accuracy_sweep.py PRESET [PRESET ...] --out DIR
        [--try 'NAME=VALUE,NAME=VALUE' ...] [--variant extrinsics|points|homography]
        [--roi]

Renders each preset with ``simulate`` (or reuses ``DIR/PRESET`` when its
``truth.json`` is there), computes the optical flow of the video once, and
runs every setting (the defaults first, then each ``--try``) through
``BlobStep`` and ``TrackingStep`` in the same process, on that flow: the
pipeline ``estimate`` runs, without recomputing the flow per setting. Each run is scored as
``bench/accuracy.py`` scores ``estimate`` (same matching and targets) and a
one-line summary per setting is printed; ``DIR/sweep.json`` keeps them.
Settings that change ``flow.*`` get one more flow pass per distinct flow
setting (the settings sharing it run on that pass).
``--roi``: every setting starts from ``blobs.roi`` = the scene's road region
(``roi.yaml``, see ``accuracy.py``).
"""

import argparse
import json
from pathlib import Path
import sys

from accuracy import evaluate, parse_set, print_table, scene_roi
from vspeed_ros.cli.estimate import open_input
from vspeed_ros.cli.simulate import simulate
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.formats.tables import empty_blobs
from vspeed_ros.core.pipeline.frame_pipeline import BlobStep, FlowStep, TrackingStep
from vspeed_ros.core.pipeline.params import validate_params
from vspeed_ros.core.render import load_preset


def parse_try(text: str) -> dict:
    """
    Parse one ``--try`` setting, ``NAME=VALUE`` pairs separated by commas.

    Parameters
    ----------
    text : str
        The setting; empty for the defaults.

    Returns
    -------
    dict
        ``{dotted name: value}``.

    """
    return dict(parse_set(item) for item in text.split(',') if item.strip())


def run_scene(name: str, out: Path, settings: list, variant: str, verbose: bool,
              roi: bool = False) -> list:
    """
    Score every setting on one preset.

    Parameters
    ----------
    name : str
        Preset name.
    out : pathlib.Path
        Work directory.
    settings : list of dict
        Parameter overrides, one dict per setting.
    variant : str
        Calibration variant.
    verbose : bool
        Print each setting's per-vehicle table.
    roi : bool
        Start every setting from the scene's road region as ``blobs.roi``.

    Returns
    -------
    list of dict
        One :func:`accuracy.evaluate` result per setting, with ``setting``.

    """
    scene = load_preset(name)
    directory = out / name
    if not (directory / 'truth.json').exists():
        print(f'sweep: rendering {name}', file=sys.stderr)
        simulate(scene, directory, progress=False)
    truth = json.loads((directory / 'truth.json').read_text())
    # Every scene on the defaults, as bench/accuracy.py runs them.
    base = validate_params({})
    if roi:
        base = validate_params({'blobs.roi': scene_roi(scene, directory)}, base=base)
    mapping = load_calibration(directory / f'calibration_{variant}.yaml').mapping
    runs = []
    for setting in settings:
        params = validate_params(setting, base=base)
        runs.append((BlobStep(params, mapping), TrackingStep(params, mapping), []))
    # One flow pass per distinct flow.* part of the settings.
    passes: dict = {}
    for index, setting in enumerate(settings):
        key = tuple(sorted((k, v) for k, v in setting.items() if k.startswith('flow.')))
        passes.setdefault(key, []).append(index)
    for key, members in passes.items():
        flow_step = FlowStep(validate_params(dict(key), base=base))
        frames, _ = open_input(str(directory / 'video.avi'), None, 30.0)
        last_stamp = None
        for frame in frames:
            flow = flow_step.process(frame.image)
            dt = None if last_stamp is None else frame.stamp - last_stamp
            last_stamp = frame.stamp
            for blob_step, tracking, entries in (runs[index] for index in members):
                blobs = (empty_blobs() if flow is None
                         else blob_step.process(flow, dt, frame.image)[1])
                tracking.process(blobs, frame.stamp, frame.index)
                entries.extend(tracking.vehicle_entry(h) for h in tracking.pop_finished())
    results = []
    for setting, (_, tracking, entries) in zip(settings, runs):
        entries.extend(tracking.vehicle_entry(h) for h in tracking.finish())
        result = evaluate(name, variant, truth, {'vehicles': entries}, scene.road.lane_width)
        result['setting'] = setting
        if verbose:
            print_table(result)
        results.append(result)
    return results


def main() -> int:
    """
    Run the sweep.

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(description='Several settings on one flow pass per '
                                                 'simulate preset, scored like accuracy.py.')
    parser.add_argument('presets', nargs='+')
    parser.add_argument('--out', type=Path, default=Path('out/sweep'),
                        help='work directory (renders are reused from it)')
    parser.add_argument('--try', dest='tries', action='append', default=[],
                        metavar='NAME=VALUE[,NAME=VALUE...]',
                        help='a setting to score beside the defaults (repeatable)')
    parser.add_argument('--variant', default='extrinsics',
                        choices=['extrinsics', 'points', 'homography'])
    parser.add_argument('--verbose', action='store_true', help='per-vehicle tables')
    parser.add_argument('--roi', action='store_true',
                        help='blobs.roi = the road region of each scene (roi.yaml)')
    args = parser.parse_args()
    settings = [{}] + [parse_try(text) for text in args.tries]
    for setting in settings:
        try:
            validate_params(setting)
        except ValueError as err:
            parser.error(f'--try: {err}')
    results = []
    for name in args.presets:
        for result in run_scene(name, args.out, settings, args.variant, args.verbose,
                                args.roi):
            results.append(result)
            setting = ','.join(f'{k}={v}' for k, v in result['setting'].items()) or 'defaults'
            print(f'{name:15s} recall {result["n_found"]}/{result["n_true"]} false '
                  f'{result["false_tracks"]}/{result["n_tracks"]} mean {result["mean_abs"]:.2f} '
                  f'max {result["max_abs"]:.2f} {result["unit"]} ({result["mean_pct"]:.2f} % / '
                  f'max {result["max_pct"]:.2f} %) live p50/p95 {result["live_p50"]:.1f}/'
                  f'{result["live_p95"]:.1f}  {setting}', flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'sweep.json').write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == '__main__':
    sys.exit(main())
