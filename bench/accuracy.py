"""
Benchmark: speed accuracy of ``estimate`` on the simulate presets.

    python bench/accuracy.py [--out DIR] [--frames N] [--variants ...] [--reuse]
                             [--set NAME=VALUE ...] [--roi] [--suite issue|robust]
                             [--calibration-only] [PRESET ...]

For every preset (default: all the issue's scenes) and calibration variant
(default: ``extrinsics`` and ``points``), renders the scene with ``simulate``,
runs ``estimate VIDEO --calibration CAL --report REPORT`` and matches its
tracks to the ground truth: a track and a vehicle match when they overlap in
time and the track's road positions are near the vehicle's (median distance
under one vehicle length plus one lane width), one-to-one by the Hungarian
method (``scipy.optimize.linear_sum_assignment``) on that median distance.

Per scene it prints the dissertation's table (measured = true speed,
computed = estimated, |error|, % error per vehicle) and a summary row:
recall (measurable true vehicles found), false tracks (tracks matched to
none, as a share of all tracks), mean and max absolute error (km/h; cm/s
for the replicas), mean % error, and the targets: replicas, every vehicle
found, mean <= 0.5 %, none over 1.5 %; the others, recall >= 95 %, false
tracks <= 5 %, mean |error| <= 1.0 km/h, max <= 3 km/h. The dissertation's
own errors are printed beside the replicas (single vehicle: mean 0.986 %;
two vehicles: 1.34 % and 0.57 %). A vehicle is *measurable* when it is fully
inside the image, at least 8 px tall, for 10 frames or more. The live speed
(what ``vehicles`` published, the report's trajectory points) is scored on
every frame from the one a matched track turns ``stable``: |error| p50 and
p95, the share of those frames within 2 published sigmas, and the share of
tracks stable within 1 s of their first measured frame. Results are
also written to ``DIR/accuracy.json``. ``--roi`` restricts the blobs to the
road region ``simulate`` writes (``roi.yaml``, ``blobs.roi``), as a real
deployment sets ``blobs.roi`` to its road.

``--suite robust`` runs the robustness set instead (``ROBUST_PRESETS``:
``robust_highway``, ``robust_urban``, ``robust_shake``,
``replica_single_real``, ``replica_pair_real``: scenes with the disturbances
of a real camera), every scene with the default parameters (as every scene: no parameter
file, only ``--set`` / ``--roi`` if given), against the
robustness targets: recall >= 95 %, false tracks <= 5 %, mean |error| <=
2 km/h, none over 5 km/h; the replicas every vehicle found and mean <= 1 %.
A summary table of every run closes the output.

The ``auto`` variant runs ``calibrate auto VIDEO --lane-width W`` (the
scene's lane width) first and compares the camera it finds with the scene's
(focal length, pitch below the horizon, height; and the wall time of the
command); a table of these closes the output and goes to
``DIR/calibration_auto.json``. ``--calibration-only`` stops there (no
``estimate`` runs).
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
from scipy.optimize import linear_sum_assignment
from vspeed_ros.cli.simulate import ROI_HEIGHT_M, ROI_MARGIN_M, simulate
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.camera.self_calibration import camera_geometry
from vspeed_ros.core.pipeline.params import load_params_yaml, validate_params
from vspeed_ros.core.render import load_preset
from vspeed_ros.core.render.presets import ROBUST_PRESETS
from vspeed_ros.core.render.render import scene_camera
from vspeed_ros.core.render.road_region import road_polygon
import yaml

SCENES = ('replica_single', 'replica_pair', 'highway', 'urban', 'hd')
#: Named sets of scenes for --suite.
SUITES = {'issue': SCENES, 'robust': ROBUST_PRESETS}
SEED_ERRORS = {'replica_single': 'dissertation: mean 0.986 %',
               'replica_pair': 'dissertation: 1.34 % and 0.57 %'}
MIN_FULL_FRAMES = 10
MIN_HEIGHT_PX = 8.0


def measurable(vehicle: dict) -> bool:
    """
    Tell whether a true vehicle can be asked of the estimator.

    Parameters
    ----------
    vehicle : dict
        A vehicle of ``truth.json``.

    Returns
    -------
    bool
        True when it is fully inside the image and at least 8 px tall in
        10 frames or more.

    """
    frames = [f for f in vehicle['frames'] if f['fully_visible'] and f['bbox'][3] >= MIN_HEIGHT_PX]
    return len(frames) >= MIN_FULL_FRAMES


def match(truth: dict, report: dict, lane_width: float) -> list:
    """
    Match estimated tracks to true vehicles, one to one.

    Parameters
    ----------
    truth : dict
        ``truth.json``.
    report : dict
        The estimate report.
    lane_width : float
        Lane width of the scene (metres), part of the gate.

    Returns
    -------
    list of tuple
        ``(truth_index, track_index)`` pairs.

    """
    vehicles, tracks = truth['vehicles'], report['vehicles']
    cost = np.full((len(vehicles), len(tracks)), np.inf)
    for i, vehicle in enumerate(vehicles):
        where = {f['frame']: (f['x'], f['y']) for f in vehicle['frames']}
        gate = vehicle['size_m'][0] + lane_width
        for j, track in enumerate(tracks):
            d = [np.hypot(p['x'] - where[p['frame']][0], p['y'] - where[p['frame']][1])
                 for p in track['trajectory'] if p['frame'] in where]
            if len(d) >= 3 and np.median(d) < gate:
                cost[i, j] = float(np.median(d))
    if not np.isfinite(cost).any():
        return []
    rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e9))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if np.isfinite(cost[r, c])]


def evaluate(name: str, variant: str, truth: dict, report: dict, lane_width: float,
             robust: bool = False) -> dict:
    """
    Score one estimate run against the truth.

    Parameters
    ----------
    name : str
        Preset name.
    variant : str
        Calibration variant.
    truth : dict
        ``truth.json``.
    report : dict
        Estimate report.
    lane_width : float
        Lane width, metres.
    robust : bool
        Score against the robustness targets (``--suite robust``).

    Returns
    -------
    dict
        ``rows`` (per matched vehicle) and the summary numbers.

    """
    replica = name.startswith('replica')
    unit, factor = ('cm/s', 100.0) if replica else ('km/h', 3.6)
    pairs = match(truth, report, lane_width)
    rows = []
    for i, j in pairs:
        vehicle, track = truth['vehicles'][i], report['vehicles'][j]
        if vehicle['speed_mps'] is None or track.get('speed_mps') is None:
            continue
        true, est = vehicle['speed_mps'] * factor, track['speed_mps'] * factor
        rows.append({'id': vehicle['id'], 'track': track['id'], 'measured': true,
                     'computed': est, 'abs_error': abs(est - true),
                     'pct_error': 100.0 * abs(est - true) / true if true else float('nan'),
                     'measurable': measurable(vehicle)})
    # Live speed, from the frame a track is stable: |published speed - true speed|,
    # and whether it is within 2 published sigmas; and how long after its first
    # measured frame a track turns stable.
    live, within, to_stable = [], [], []
    for i, j in pairs:
        true_at = {f['frame']: f['speed_mps'] for f in truth['vehicles'][i]['frames']}
        points = report['vehicles'][j]['trajectory']
        for p in points:
            if p.get('stable') and p['frame'] in true_at and p['speed_mps'] is not None:
                error = abs(p['speed_mps'] - true_at[p['frame']])
                live.append(error * factor)
                within.append(error <= 2.0 * (p.get('speed_sigma_mps') or 0.0))
        first = next((p['t'] for p in points if p.get('measured')), None)
        stable = next((p['t'] for p in points if p.get('stable')), None)
        if first is not None:
            to_stable.append(float('inf') if stable is None else max(stable - first, 0.0))
    wanted = [v['id'] for v in truth['vehicles'] if measurable(v)]
    found = {r['id'] for r in rows if r['measurable']}
    matched_tracks = {j for _, j in pairs}
    scored = [r for r in rows if r['measurable']]
    errors = np.array([r['abs_error'] for r in scored])
    pct = np.array([r['pct_error'] for r in scored])
    summary = {
        'scene': name, 'variant': variant, 'unit': unit, 'rows': rows,
        'recall': len(found) / len(wanted) if wanted else float('nan'),
        'n_true': len(wanted), 'n_found': len(found), 'n_tracks': len(report['vehicles']),
        'false_tracks': len(report['vehicles']) - len(matched_tracks),
        'mean_abs': float(errors.mean()) if errors.size else float('nan'),
        'max_abs': float(errors.max()) if errors.size else float('nan'),
        'mean_pct': float(pct.mean()) if pct.size else float('nan'),
        'max_pct': float(pct.max()) if pct.size else float('nan'),
        'live_p50': float(np.percentile(live, 50)) if live else float('nan'),
        'live_p95': float(np.percentile(live, 95)) if live else float('nan'),
        'live_within_2sigma': float(np.mean(within)) if within else float('nan'),
        'stable_within_1s': (float(np.mean(np.array(to_stable) <= 1.0)) if to_stable
                             else float('nan')),
        'to_stable_s_p50': (float(np.median(to_stable)) if to_stable else float('nan')),
    }
    summary['false_rate'] = (summary['false_tracks'] / summary['n_tracks']
                             if summary['n_tracks'] else 0.0)
    if robust and replica:
        checks = {'every vehicle found': summary['recall'] == 1.0,
                  'mean <= 1 %': summary['mean_pct'] <= 1.0}
    elif robust:
        checks = {'recall >= 95 %': summary['recall'] >= 0.95,
                  'false tracks <= 5 %': summary['false_rate'] <= 0.05,
                  'mean <= 2 km/h': summary['mean_abs'] <= 2.0,
                  'max <= 5 km/h': summary['max_abs'] <= 5.0}
    elif replica:
        checks = {'every vehicle found': summary['recall'] == 1.0,
                  'mean <= 0.5 %': summary['mean_pct'] <= 0.5,
                  'none over 1.5 %': summary['max_pct'] <= 1.5}
    else:
        checks = {'recall >= 95 %': summary['recall'] >= 0.95,
                  'false tracks <= 5 %': summary['false_rate'] <= 0.05,
                  'mean <= 1.0 km/h': summary['mean_abs'] <= 1.0,
                  'max <= 3 km/h': summary['max_abs'] <= 3.0}
    summary['targets'] = checks
    return summary


def print_table(result: dict) -> None:
    """
    Print the per-vehicle table and the summary of one run.

    Parameters
    ----------
    result : dict
        From :func:`evaluate`.

    """
    unit = result['unit']
    print(f'\n== {result["scene"]} ({result["variant"]} calibration)')
    print(f'{"id":>4} {"track":>5} {"measured " + unit:>15} {"computed " + unit:>15} '
          f'{"|error|":>9} {"% error":>8}')
    for row in result['rows']:
        mark = '' if row['measurable'] else '  (not measurable: excluded)'
        print(f'{row["id"]:>4} {row["track"]:>5} {row["measured"]:15.3f} '
              f'{row["computed"]:15.3f} {row["abs_error"]:9.3f} {row["pct_error"]:8.2f}{mark}')
    missed = result['targets']
    print(f'recall {result["n_found"]}/{result["n_true"]} ({100 * result["recall"]:.0f} %), '
          f'false tracks {result["false_tracks"]}/{result["n_tracks"]}, '
          f'mean |error| {result["mean_abs"]:.3f} {unit}, max {result["max_abs"]:.3f} {unit}, '
          f'mean {result["mean_pct"]:.2f} %  '
          f'{SEED_ERRORS.get(result["scene"], "")}')
    print(f'live speed |error| per published stable frame: p50 {result["live_p50"]:.2f}, '
          f'p95 {result["live_p95"]:.2f} {unit}, within 2 sigma '
          f'{100 * result["live_within_2sigma"]:.0f} %; tracks stable within 1 s of their '
          f'first measured frame {100 * result["stable_within_1s"]:.0f} % (median '
          f'{result["to_stable_s_p50"]:.2f} s)')
    print('targets: ' + ', '.join(f'{k}: {"ok" if v else "MISSED"}' for k, v in missed.items()))


def print_summary(results: list) -> None:
    """
    Print one line per run: recall, false tracks, errors, targets.

    Parameters
    ----------
    results : list of dict
        From :func:`evaluate`.

    """
    if not results:
        return
    print(f'\n{"scene":<22} {"calibration":<11} {"recall":>8} {"false":>7} {"mean":>8} '
          f'{"max":>8} {"mean %":>7}  targets')
    for r in results:
        missed = [k for k, ok in r['targets'].items() if not ok]
        print(f'{r["scene"]:<22} {r["variant"]:<11} {r["n_found"]:>3}/{r["n_true"]:<4} '
              f'{r["false_tracks"]:>3}/{r["n_tracks"]:<3} {r["mean_abs"]:8.2f} '
              f'{r["max_abs"]:8.2f} {r["mean_pct"]:7.2f}  '
              f'{"all met" if not missed else "MISSED " + ", ".join(missed)}  ({r["unit"]})')


def scene_roi(scene: object, directory: Path) -> list:
    """
    Return the road region polygon of a rendered scene.

    Parameters
    ----------
    scene : Scene
        The scene.
    directory : pathlib.Path
        Its ``simulate`` output: ``roi.yaml`` is read, or (renders made
        before it existed) the polygon is computed as ``simulate`` does.

    Returns
    -------
    list of float
        ``blobs.roi``: ``[u1, v1, u2, v2, ...]``.

    """
    path = directory / 'roi.yaml'
    if path.exists():
        return list(load_params_yaml(path)['blobs.roi'])
    scale = scene.road.lane_width / 3.5
    return road_polygon(scene, scene_camera(scene), height_m=ROI_HEIGHT_M * scale,
                        margin_m=ROI_MARGIN_M * scale)


def set_params(extra: dict, out: Path) -> Path | None:
    """
    Write the ``--set`` parameters to a parameter file.

    Parameters
    ----------
    extra : dict
        ``{dotted name: value}`` given with ``--set``.
    out : pathlib.Path
        File to write when ``extra`` is not empty.

    Returns
    -------
    pathlib.Path or None
        The file to pass to ``estimate``; None (the defaults) without ``--set``.

    """
    if not extra:
        return None
    document = {'/**': {'ros__parameters': {k: list(v) if isinstance(v, tuple) else v
                                            for k, v in extra.items()}}}
    out.write_text(yaml.safe_dump(document))
    return out


def parse_set(text: str) -> tuple[str, object]:
    """
    Parse one ``--set NAME=VALUE`` (the value as YAML).

    Parameters
    ----------
    text : str
        ``name=value``.

    Returns
    -------
    tuple
        ``(name, value)``.

    Raises
    ------
    argparse.ArgumentTypeError
        Without ``=``, or for a value that is not YAML.

    """
    name, sep, value = text.partition('=')
    if not sep or not name:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE, got {text!r}')
    try:
        return name.strip(), yaml.safe_load(value)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f'{text!r}: value is not YAML ({err})') from err


def run_estimate(video: Path, calibration: Path, report: Path,
                 params: Path | None = None) -> None:
    """
    Run the ``estimate`` command on a video.

    Parameters
    ----------
    video : pathlib.Path
        Input video.
    calibration : pathlib.Path
        Calibration file.
    report : pathlib.Path
        Report JSON to write.
    params : pathlib.Path, optional
        Parameter file (``--params``).

    Raises
    ------
    RuntimeError
        If ``estimate`` fails; the message holds its last stderr line.

    """
    command = [sys.executable, '-m', 'vspeed_ros.cli.estimate', str(video), '--calibration',
               str(calibration), '--report', str(report), '--force', '--quiet']
    if params is not None:
        command += ['--params', str(params)]
    result = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ))
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ['(no output)'])[-1]
        raise RuntimeError(f'estimate failed on {video}: {last}')


def run_auto_calibration(video: Path, lane_width: float, out: Path) -> dict:
    """
    Run ``calibrate auto`` with the scene's lane width.

    Parameters
    ----------
    video : pathlib.Path
        Rendered video.
    lane_width : float
        The scene's lane width, metres (the scale cue).
    out : pathlib.Path
        Calibration file to write (``calibration_auto.yaml``; the check
        picture beside it).

    Returns
    -------
    dict
        Its ``self_calibration`` block.

    Raises
    ------
    RuntimeError
        If ``calibrate auto`` fails; the message holds its last stderr line.

    """
    command = [sys.executable, '-m', 'vspeed_ros.cli.calibrate', 'auto', str(video),
               '--lane-width', str(lane_width), '-o', str(out)]
    result = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ))
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ['(no output)'])[-1]
        raise RuntimeError(f'calibrate auto failed on {video}: {last}')
    return yaml.safe_load(out.read_text())['self_calibration']


def compare_auto_calibration(name: str, scene, video: Path, out: Path) -> dict:
    """
    Run ``calibrate auto`` on a rendered scene and compare its camera with the scene's.

    Parameters
    ----------
    name : str
        Preset name.
    scene : vspeed_ros.core.render.scene.Scene
        The rendered scene (its camera is the truth; its lane width the cue).
    video : pathlib.Path
        Rendered video.
    out : pathlib.Path
        Calibration file to write.

    Returns
    -------
    dict
        ``scene``, ``frames``, ``f``, ``pitch``, ``height`` (each ``[found,
        true]``), ``f_error_pct``, ``pitch_error_deg``, ``height_error_pct``,
        ``distortion_k1`` and ``seconds`` (wall time of the command).

    Raises
    ------
    RuntimeError
        If ``calibrate auto`` fails.

    """
    start = time.monotonic()
    block = run_auto_calibration(video, scene.road.lane_width, out)
    seconds = time.monotonic() - start
    camera = scene_camera(scene)
    truth = camera_geometry(camera.K, camera.R, camera.t)
    f_true = float(camera.K[0, 0])
    return {'scene': name, 'frames': scene.frames,
            'f': [block['focal_px'], f_true], 'pitch': [block['pitch_deg'], truth.pitch_deg],
            'height': [block['height_m'], truth.height_m],
            'f_error_pct': (block['focal_px'] / f_true - 1.0) * 100.0,
            'pitch_error_deg': block['pitch_deg'] - truth.pitch_deg,
            'height_error_pct': (block['height_m'] / truth.height_m - 1.0) * 100.0,
            'distortion_k1': block.get('distortion', {}).get('k1', 0.0),
            'seconds': seconds}


def print_calibration_table(rows: list) -> None:
    """
    Print the ``calibrate auto`` comparison table.

    Parameters
    ----------
    rows : list of dict
        :func:`compare_auto_calibration` results.

    """
    if not rows:
        return
    print('\ncalibrate auto --lane-width (scene lane width) vs the scene camera; targets '
          'f within 5 %, pitch within 1 deg')
    print(f'{"scene":<16} {"frames":>6} {"f found/true px":>22} {"pitch found/true":>22} '
          f'{"height found/true m":>24} {"k1":>7} {"time s":>7} target')
    for r in rows:
        ok = abs(r['f_error_pct']) <= 5.0 and abs(r['pitch_error_deg']) <= 1.0
        print(f'{r["scene"]:<16} {r["frames"]:>6} '
              f'{r["f"][0]:7.1f}/{r["f"][1]:6.1f} ({r["f_error_pct"]:+5.1f}%) '
              f'{r["pitch"][0]:6.2f}/{r["pitch"][1]:6.2f} ({r["pitch_error_deg"]:+5.2f}) '
              f'{r["height"][0]:6.2f}/{r["height"][1]:6.2f} ({r["height_error_pct"]:+6.1f}%) '
              f'{r["distortion_k1"]:7.3f} {r["seconds"]:7.1f} {"met" if ok else "MISSED"}')


def to_truth_frame(report: dict, found: Path, true: Path) -> dict:
    """
    Move a report's road positions from an auto calibration's frame into the scene's.

    ``calibrate auto`` chooses its own road frame (y along the traffic); the
    rigid motion (rotation, possibly a reflection, and translation) that
    best maps road points of the image under the found camera onto the same
    pixels' road points under the true camera (Procrustes on a grid of road
    pixels) carries the trajectories over, for matching only: speeds are
    left as estimated.

    Parameters
    ----------
    report : dict
        Estimate report with the auto calibration.
    found, true : pathlib.Path
        The auto calibration and the scene's extrinsics calibration.

    Returns
    -------
    dict
        The report with trajectory ``x, y`` in the scene's frame.

    """
    a, b = load_calibration(found).mapping, load_calibration(true).mapping
    width, height = load_calibration(true).width, load_calibration(true).height
    u, v = np.meshgrid(np.linspace(0, width - 1, 16), np.linspace(0.5 * height, height - 1, 8))
    xa, ya = a.image_to_road(u.ravel(), v.ravel())
    xb, yb = b.image_to_road(u.ravel(), v.ravel())
    ok = np.isfinite(xa) & np.isfinite(xb)
    P, Q = np.column_stack([xa[ok], ya[ok]]), np.column_stack([xb[ok], yb[ok]])
    pm, qm = P.mean(axis=0), Q.mean(axis=0)
    U, _, Vt = np.linalg.svd((P - pm).T @ (Q - qm))
    M = U @ Vt          # rotation or reflection: q = (p - pm) M + qm
    for vehicle in report['vehicles']:
        for point in vehicle['trajectory']:
            q = (np.array([point['x'], point['y']]) - pm) @ M + qm
            point['x'], point['y'] = float(q[0]), float(q[1])
    return report


def main() -> int:
    """
    Run the benchmark.

    Returns
    -------
    int
        0 when every run completed (targets missed or not), 1 otherwise.

    """
    parser = argparse.ArgumentParser(description='Speed accuracy of estimate on the '
                                                 'simulate presets.')
    parser.add_argument('presets', nargs='*', default=None,
                        help="presets to run (default: the suite's)")
    parser.add_argument('--suite', choices=sorted(SUITES), default='issue',
                        help='named set of scenes and its targets: issue (default; the '
                             "issue's scenes) or robust (the disturbances of a real camera); "
                             'every scene on the default parameters')
    parser.add_argument('--out', type=Path, default=Path('out/accuracy'),
                        help='work directory (default out/accuracy)')
    parser.add_argument('--frames', type=int, default=None,
                        help="render N frames of each preset (more than the preset's: the "
                             'road goes on after its traffic)')
    parser.add_argument('--variants', nargs='+', default=['extrinsics', 'points'],
                        choices=['extrinsics', 'points', 'homography', 'auto'],
                        help='calibrations to run; auto: calibrate auto on the video with '
                             'the lane-width cue')
    parser.add_argument('--set', dest='overrides', type=parse_set, action='append',
                        default=[], metavar='NAME=VALUE',
                        help='estimate parameter for every scene, e.g. '
                             'segmentation.low_factor=0.5 (repeatable)')
    parser.add_argument('--reuse', action='store_true',
                        help='keep a scene already rendered in the work directory')
    parser.add_argument('--roi', action='store_true',
                        help='set blobs.roi to the road region of each scene (roi.yaml)')
    parser.add_argument('--calibration-only', action='store_true',
                        help='with --variants auto: only compare the calibrate auto camera '
                             "with the scene's, no estimate runs")
    args = parser.parse_args()
    extra = dict(args.overrides)
    try:
        validate_params(extra)
    except ValueError as err:
        parser.error(f'--set: {err}')
    robust = args.suite == 'robust'
    presets = args.presets or SUITES[args.suite]
    results, calibrations, failures = [], [], 0
    for name in presets:
        scene = load_preset(name)
        if args.frames is not None:
            scene = scene.with_overrides(frames=args.frames)
        directory = args.out / name
        if args.reuse and (directory / 'truth.json').is_file() and \
                (directory / 'video.avi').is_file():
            print(f'accuracy: reusing the rendered {directory}', file=sys.stderr)
        else:
            print(f'accuracy: rendering {name} ({scene.frames} frames)', file=sys.stderr)
            simulate(scene, directory, progress=False)
        truth = json.loads((directory / 'truth.json').read_text())
        scene_extra = dict(extra, **{'blobs.roi': scene_roi(scene, directory)}) if args.roi \
            else extra
        # Every scene runs on the defaults (toys, cars and trucks alike).
        params = set_params(scene_extra, directory / 'params_set.yaml')
        for variant in args.variants:
            report_path = directory / f'report_{variant}.json'
            if not args.calibration_only:
                print(f'accuracy: estimate {name} with {variant} calibration',
                      file=sys.stderr)
            try:
                if variant == 'auto':
                    row = compare_auto_calibration(name, scene, directory / 'video.avi',
                                                   directory / 'calibration_auto.yaml')
                    calibrations.append(row)
                    print(f'accuracy: auto {name}: f {row["f"][0]:.1f} px (true '
                          f'{row["f"][1]:g}), pitch {row["pitch"][0]:.2f} deg (true '
                          f'{row["pitch"][1]:.2f}), height {row["height"][0]:.2f} m (true '
                          f'{row["height"][1]:.2f}), {row["seconds"]:.1f} s', file=sys.stderr)
                if args.calibration_only:
                    continue
                run_estimate(directory / 'video.avi', directory / f'calibration_{variant}.yaml',
                             report_path, params)
            except RuntimeError as err:
                print(f'accuracy: {err}', file=sys.stderr)
                failures += 1
                continue
            report = json.loads(report_path.read_text())
            if variant == 'auto':
                report = to_truth_frame(report, directory / 'calibration_auto.yaml',
                                        directory / 'calibration_extrinsics.yaml')
            result = evaluate(name, variant, truth, report, scene.road.lane_width, robust)
            print_table(result)
            results.append(result)
    print_summary(results)
    print_calibration_table(calibrations)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'accuracy.json').write_text(json.dumps(results, indent=1))
    if calibrations:
        (args.out / 'calibration_auto.json').write_text(json.dumps(calibrations, indent=1))
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
