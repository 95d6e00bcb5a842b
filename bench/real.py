"""
Benchmark: tracks of ``estimate`` on real clips against hand-drawn boxes.

    python bench/real.py [--out DIR] [--truth-dir DIR] [--clips-dir DIR] [--margin PX]
                         [--reuse | --report-dir DIR] [--extra-args ARGS]
                         [--no-baseline] [--overlay] [CLIP ...]

For every clip that has a truth file ``bench/real_truth/<clip stem>.json``
(default: all of them; or the clips named, by file name or stem), runs
``estimate CLIP --report DIR/<stem>/report.json`` with the default parameters
and no calibration (tracks in image space), and scores the report's
trajectory points (``vehicles[].trajectory[]``: ``frame``, ``u``, ``v``) on
the annotated frames. The report holds only the vehicles that reached an id:
those are what count.

Scoring, per annotated frame (boxes and ignore regions grown by ``--margin``
px, default 2):

* a truth box is *found* when some track's point at that frame lies inside
  it; it is a *duplicate* when two or more track points lie inside it;
* a track point is *on a vehicle* when it lies inside some truth box,
  *ignored* when it lies only inside an ignore region (a partly visible or
  tiny vehicle: neither found nor false), else *false*;
* an *id switch* is a vehicle (``vid``) annotated on two consecutive
  annotated frames, found on both, by different track ids (where several
  points lie in a box, the one nearest the box centre is its track).

Per clip and overall it prints a Markdown table: frames annotated, truth
vehicles (distinct ``vid``) and boxes, boxes found, recall (found / boxes),
points on vehicles, false points, precision (on vehicles / (on vehicles +
false)), duplicates and id switches, and the targets: found >= 90 % and
>= 90 % of the track points on a vehicle. The same rows are printed for a
baseline (``--no-baseline`` leaves it out): OpenCV's MOG2 background
subtractor (defaults, shadows dropped), median blur 5, connected components
of at least 30 px, greedy nearest-neighbour tracks (centroid within 30 px of
the previous frame's), scored identically.

Writes ``DIR/real.json`` (the numbers), ``DIR/<stem>/report.json`` and
``DIR/<stem>/contact.png`` (``contact_baseline.png`` for the baseline): the
annotated frames in a grid, truth boxes green (magenta when not found),
ignore regions thin grey, track points as filled circles with the track id,
yellow on a vehicle, red when false, grey when ignored; each tile captioned
with its frame index and counts. ``--extra-args`` passes options through to
``estimate`` (experiments: the table then says so). Exit status 0 when every
clip was scored (targets met or not), 1 on a missing clip, a malformed truth
file or a failed ``estimate`` (one line naming it).
"""

import argparse
import json
import math
import os
from pathlib import Path
import shlex
import shutil
import subprocess
import sys
import time

import cv2
import numpy as np
from vspeed_ros.core.output.report import validate_report

BENCH_DIR = Path(__file__).resolve().parent
TRUTH_DIR = BENCH_DIR / 'real_truth'
# The shared clips, beside the project root (../shared/data/traffic).
CLIPS_DIR = BENCH_DIR.parent.parent / 'shared' / 'data' / 'traffic'
MARGIN_PX = 2.0
TARGET_RECALL = 0.90
TARGET_PRECISION = 0.90
# Baseline: components of at least this many pixels, tracks gated at this distance.
BASE_MIN_AREA = 30
BASE_GATE_PX = 30.0
BASE_SHADOW = 127
# Contact sheet: width of one tile, at most this many tiles a row, caption band.
TILE_WIDTH = 640
SHEET_WIDTH = 2000
CAPTION_PX = 26
HEADER_PX = 56
# Colours (BGR).
GREEN, MAGENTA, GREY = (0, 200, 0), (255, 0, 255), (150, 150, 150)
YELLOW, RED, WHITE = (0, 230, 255), (0, 0, 255), (255, 255, 255)
KEYS = ('frames', 'vehicles', 'boxes', 'found', 'on_vehicle', 'false', 'ignored',
        'duplicates', 'id_switches')


class RealError(Exception):
    """A problem with an input; the message is one line naming it."""


def _box(value: object, where: str) -> list[float]:
    """
    Check one ``[x0, y0, x1, y1]`` box of a truth file.

    Parameters
    ----------
    value : object
        The JSON value.
    where : str
        Its place in the file, for the message.

    Returns
    -------
    list of float
        The box.

    Raises
    ------
    RealError
        When it is not four finite numbers with ``x0 <= x1`` and ``y0 <= y1``.

    """
    if (not isinstance(value, list) or len(value) != 4
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                       and math.isfinite(x) for x in value)):
        raise RealError(f'{where}: expected [x0, y0, x1, y1], got {json.dumps(value)[:60]}')
    x0, y0, x1, y1 = (float(x) for x in value)
    if x1 < x0 or y1 < y0:
        raise RealError(f'{where}: x1 < x0 or y1 < y0 in {value}')
    return [x0, y0, x1, y1]


def check_truth(truth: object, name: str) -> dict:
    """
    Check a truth document and return it normalised.

    Parameters
    ----------
    truth : object
        The parsed JSON.
    name : str
        The file, for messages.

    Returns
    -------
    dict
        ``clip``, ``width``, ``height`` and ``frames`` (sorted by frame, each
        with ``frame``, ``vehicles`` (``vid``, ``box``) and ``ignore``).

    Raises
    ------
    RealError
        Naming the file and the first problem.

    """
    if not isinstance(truth, dict):
        raise RealError(f'{name}: expected a JSON object')
    for key in ('clip', 'frames'):
        if key not in truth:
            raise RealError(f'{name}: no "{key}"')
    if not isinstance(truth['clip'], str) or not truth['clip']:
        raise RealError(f'{name}: "clip" must be a file name')
    if not isinstance(truth['frames'], list) or not truth['frames']:
        raise RealError(f'{name}: "frames" must be a non-empty list')
    frames, seen = [], set()
    for i, entry in enumerate(truth['frames']):
        where = f'{name}: frames[{i}]'
        if not isinstance(entry, dict) or not isinstance(entry.get('frame'), int) \
                or isinstance(entry.get('frame'), bool) or entry['frame'] < 0:
            raise RealError(f'{where}: "frame" must be a frame index (int >= 0)')
        if entry['frame'] in seen:
            raise RealError(f'{where}: frame {entry["frame"]} annotated twice')
        seen.add(entry['frame'])
        vehicles, vids = [], set()
        if not isinstance(entry.get('vehicles', []), list) \
                or not isinstance(entry.get('ignore', []), list):
            raise RealError(f'{where}: "vehicles" and "ignore" must be lists')
        for j, vehicle in enumerate(entry.get('vehicles', [])):
            if not isinstance(vehicle, dict) or 'vid' not in vehicle or 'box' not in vehicle:
                raise RealError(f'{where}.vehicles[{j}]: needs "vid" and "box"')
            if vehicle['vid'] in vids:
                raise RealError(f'{where}.vehicles[{j}]: vid {vehicle["vid"]} twice in a frame')
            vids.add(vehicle['vid'])
            vehicles.append({'vid': vehicle['vid'],
                             'box': _box(vehicle['box'], f'{where}.vehicles[{j}].box')})
        ignore = [_box(b, f'{where}.ignore[{j}]') for j, b in enumerate(entry.get('ignore', []))]
        frames.append({'frame': entry['frame'], 'vehicles': vehicles, 'ignore': ignore})
    frames.sort(key=lambda f: f['frame'])
    return {'clip': truth['clip'], 'width': truth.get('width'), 'height': truth.get('height'),
            'method': truth.get('method', ''), 'frames': frames}


def load_truth(path: Path) -> dict:
    """
    Read and check a truth file.

    Parameters
    ----------
    path : pathlib.Path
        ``bench/real_truth/<stem>.json``.

    Returns
    -------
    dict
        From :func:`check_truth`.

    Raises
    ------
    RealError
        Unreadable, not JSON, or malformed; the message names the file.

    """
    try:
        document = json.loads(path.read_text())
    except OSError as err:
        raise RealError(f'{path}: cannot read it ({err.strerror})') from err
    except ValueError as err:
        raise RealError(f'{path}: not JSON ({err})') from err
    return check_truth(document, str(path))


def inside(u: float, v: float, box: list[float], margin: float) -> bool:
    """
    Tell whether a point lies inside a box grown by a margin.

    Parameters
    ----------
    u, v : float
        Image point, px.
    box : list of float
        ``[x0, y0, x1, y1]``.
    margin : float
        Growth on every side, px.

    Returns
    -------
    bool
        True inside or on the border.

    """
    return (box[0] - margin <= u <= box[2] + margin) and (box[1] - margin <= v <= box[3] + margin)


def points_at(tracks: list[dict], frames: set[int]) -> dict[int, list[tuple]]:
    """
    Collect the track points of the annotated frames.

    Parameters
    ----------
    tracks : list of dict
        Report ``vehicles``: ``id`` and ``trajectory`` (``frame``, ``u``, ``v``).
    frames : set of int
        The annotated frames.

    Returns
    -------
    dict
        ``{frame: [(track id, u, v), ...]}``.

    """
    found: dict[int, list[tuple]] = {f: [] for f in frames}
    for track in tracks:
        for point in track['trajectory']:
            if point['frame'] in found:
                found[point['frame']].append((track['id'], float(point['u']), float(point['v'])))
    return found


def score(truth: dict, tracks: list[dict], margin: float = MARGIN_PX) -> dict:
    """
    Score tracks against the boxes of one clip.

    Parameters
    ----------
    truth : dict
        From :func:`check_truth`.
    tracks : list of dict
        Report ``vehicles`` (``id``, ``trajectory`` of ``frame``, ``u``, ``v``).
    margin : float, optional
        Growth of boxes and ignore regions, px.

    Returns
    -------
    dict
        The counts (``frames``, ``vehicles``, ``boxes``, ``found``,
        ``on_vehicle``, ``false``, ``ignored``, ``duplicates``,
        ``id_switches``), ``recall``, ``precision`` and ``per_frame``: per
        annotated frame its counts, ``points`` (``id``, ``u``, ``v``,
        ``kind``: 'on', 'false' or 'ignored'), ``boxes`` (``vid``, ``box``,
        ``found``, ``track``: the id of the point nearest its centre or None)
        and ``switches`` (vids whose track changed since the previous
        annotated frame).

    """
    frames = truth['frames']
    at = points_at(tracks, {f['frame'] for f in frames})
    per_frame, previous = [], {}
    for entry in frames:
        points = at[entry['frame']]
        boxes = []
        for vehicle in entry['vehicles']:
            box = vehicle['box']
            cu, cv = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
            held = sorted((math.hypot(u - cu, v - cv), tid) for tid, u, v in points
                          if inside(u, v, box, margin))
            boxes.append({'vid': vehicle['vid'], 'box': box, 'found': bool(held),
                          'n_points': len(held), 'track': held[0][1] if held else None})
        kinds = []
        for tid, u, v in points:
            if any(inside(u, v, b['box'], margin) for b in entry['vehicles']):
                kind = 'on'
            elif any(inside(u, v, b, margin) for b in entry['ignore']):
                kind = 'ignored'
            else:
                kind = 'false'
            kinds.append({'id': tid, 'u': u, 'v': v, 'kind': kind})
        current = {b['vid']: b['track'] for b in boxes if b['found']}
        switches = sorted((vid for vid, tid in current.items()
                           if vid in previous and previous[vid] != tid), key=str)
        previous = current
        per_frame.append({
            'frame': entry['frame'], 'boxes': boxes, 'ignore': entry['ignore'],
            'points': kinds, 'switches': switches,
            'n_boxes': len(boxes), 'found': sum(b['found'] for b in boxes),
            'on_vehicle': sum(p['kind'] == 'on' for p in kinds),
            'false': sum(p['kind'] == 'false' for p in kinds),
            'ignored': sum(p['kind'] == 'ignored' for p in kinds),
            'duplicates': sum(b['n_points'] >= 2 for b in boxes)})
    result = {
        'frames': len(frames),
        'vehicles': len({v['vid'] for f in frames for v in f['vehicles']}),
        'boxes': sum(f['n_boxes'] for f in per_frame),
        'found': sum(f['found'] for f in per_frame),
        'on_vehicle': sum(f['on_vehicle'] for f in per_frame),
        'false': sum(f['false'] for f in per_frame),
        'ignored': sum(f['ignored'] for f in per_frame),
        'duplicates': sum(f['duplicates'] for f in per_frame),
        'id_switches': sum(len(f['switches']) for f in per_frame),
        'per_frame': per_frame}
    return dict(result, **rates(result))


def rates(counts: dict) -> dict:
    """
    Return recall and precision of a set of counts.

    Parameters
    ----------
    counts : dict
        With ``boxes``, ``found``, ``on_vehicle`` and ``false``.

    Returns
    -------
    dict
        ``recall`` (found / boxes) and ``precision`` (on vehicle / (on
        vehicle + false)); NaN where the denominator is 0.

    """
    points = counts['on_vehicle'] + counts['false']
    return {'recall': counts['found'] / counts['boxes'] if counts['boxes'] else float('nan'),
            'precision': counts['on_vehicle'] / points if points else float('nan')}


def total(results: list[dict]) -> dict:
    """
    Add up the counts of several clips.

    Parameters
    ----------
    results : list of dict
        From :func:`score`.

    Returns
    -------
    dict
        The summed counts (``vehicles`` summed per clip) with their rates.

    """
    counts = {key: sum(r[key] for r in results) for key in KEYS}
    return dict(counts, **rates(counts))


def baseline_tracks(clip: Path) -> list[dict]:
    """
    Track a clip with the MOG2 baseline.

    MOG2 background subtraction (OpenCV defaults, ``detectShadows=True``,
    shadow pixels dropped), median blur 5, connected components of at least
    ``BASE_MIN_AREA`` px; each centroid continues the track whose previous
    frame's centroid is nearest, within ``BASE_GATE_PX`` (greedy, nearest
    pairs first), or starts a track.

    Parameters
    ----------
    clip : pathlib.Path
        The video.

    Returns
    -------
    list of dict
        Report-shaped vehicles: ``id`` and ``trajectory`` (``frame``, ``u``, ``v``).

    """
    capture = cv2.VideoCapture(str(clip))
    subtractor = cv2.createBackgroundSubtractorMOG2(detectShadows=True)
    tracks: list[dict] = []
    last: list[tuple[int, np.ndarray]] = []
    frame = 0
    while True:
        ok, image = capture.read()
        if not ok:
            break
        mask = subtractor.apply(image)
        mask = cv2.medianBlur(np.where(mask > BASE_SHADOW, 255, 0).astype(np.uint8), 5)
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
        points = [centroids[i] for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= BASE_MIN_AREA]
        pairs = sorted((float(np.hypot(*(p - q))), a, b) for a, (_, q) in enumerate(last)
                       for b, p in enumerate(points))
        owner, used = {}, set()
        for d, a, b in pairs:
            if d <= BASE_GATE_PX and a not in used and b not in owner:
                owner[b] = last[a][0]
                used.add(a)
        last = []
        for b, p in enumerate(points):
            if b not in owner:
                owner[b] = len(tracks)
                tracks.append({'id': len(tracks) + 1, 'trajectory': []})
            tracks[owner[b]]['trajectory'].append({'frame': frame, 'u': float(p[0]),
                                                   'v': float(p[1])})
            last.append((owner[b], p))
        frame += 1
    capture.release()
    return tracks


def read_frames(clip: Path, wanted: set[int]) -> dict[int, np.ndarray]:
    """
    Read some frames of a video by 0-based sequential index.

    Parameters
    ----------
    clip : pathlib.Path
        The video.
    wanted : set of int
        Frame indices.

    Returns
    -------
    dict
        ``{index: BGR image}`` of those that exist.

    """
    capture = cv2.VideoCapture(str(clip))
    images, index = {}, 0
    while index <= max(wanted):
        ok, image = capture.read()
        if not ok:
            break
        if index in wanted:
            images[index] = image
        index += 1
    capture.release()
    return images


def contact_sheet(images: dict[int, np.ndarray], result: dict, title: str,
                  path: Path) -> None:
    """
    Write the annotated frames with boxes and track points in a grid.

    Parameters
    ----------
    images : dict
        ``{frame: BGR image}``.
    result : dict
        From :func:`score`.
    title : str
        First line of the sheet.
    path : pathlib.Path
        PNG to write.

    """
    height, width = next(iter(images.values())).shape[:2]
    n = len(result['per_frame'])
    columns = max(1, min(n, 4 if n > 12 else 3))
    tile_w = min(TILE_WIDTH, SHEET_WIDTH // columns)
    scale = tile_w / width
    tile_h = int(round(height * scale))
    rows = -(-n // columns)
    sheet = np.full((HEADER_PX + rows * (tile_h + CAPTION_PX), columns * tile_w, 3), 32, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(sheet, title, (6, 22), font, 0.6, WHITE, 1, cv2.LINE_AA)
    cv2.putText(sheet, 'boxes: green found, magenta not found, grey thin ignore;  points '
                '(track id): yellow on a vehicle, red false, grey ignored', (6, 46), font, 0.45,
                (200, 200, 200), 1, cv2.LINE_AA)

    def at(x: float, y: float) -> tuple[int, int]:
        return int(round(x * scale)), int(round(y * scale))

    def label(image: np.ndarray, text: str, where: tuple[int, int], colour: tuple) -> None:
        cv2.putText(image, text, where, font, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(image, text, where, font, 0.5, colour, 1, cv2.LINE_AA)

    for k, entry in enumerate(result['per_frame']):
        image = images.get(entry['frame'])
        tile = np.zeros((tile_h, tile_w, 3), np.uint8)
        if image is not None:
            tile = cv2.resize(image, (tile_w, tile_h), interpolation=cv2.INTER_LINEAR)
        for box in entry['ignore']:
            cv2.rectangle(tile, at(box[0], box[1]), at(box[2], box[3]), GREY, 1)
        for box in entry['boxes']:
            colour = GREEN if box['found'] else MAGENTA
            b = box['box']
            cv2.rectangle(tile, at(b[0], b[1]), at(b[2], b[3]), colour, 2)
            x, y = at(b[0], b[1])
            label(tile, f'v{box["vid"]}', (x + 2, max(12, y - 4)), colour)
        for point in entry['points']:
            colour = {'on': YELLOW, 'false': RED, 'ignored': GREY}[point['kind']]
            x, y = at(point['u'], point['v'])
            cv2.circle(tile, (x, y), 5, (0, 0, 0), -1, cv2.LINE_AA)
            cv2.circle(tile, (x, y), 4, colour, -1, cv2.LINE_AA)
            label(tile, str(point['id']), (x + 7, y + 5), WHITE)
        row, column = divmod(k, columns)
        y0, x0 = HEADER_PX + row * (tile_h + CAPTION_PX), column * tile_w
        switches = f', switch {",".join(map(str, entry["switches"]))}' \
            if entry['switches'] else ''
        caption = (f'frame {entry["frame"]}: found {entry["found"]}/{entry["n_boxes"]}, '
                   f'on {entry["on_vehicle"]}, false {entry["false"]}, '
                   f'ign {entry["ignored"]}, dup {entry["duplicates"]}{switches}')
        cv2.putText(sheet, caption, (x0 + 4, y0 + 18), font, 0.45, WHITE, 1, cv2.LINE_AA)
        sheet[y0 + CAPTION_PX:y0 + CAPTION_PX + tile_h, x0:x0 + tile_w] = tile
        cv2.rectangle(sheet, (x0, y0 + CAPTION_PX),
                      (x0 + tile_w - 1, y0 + CAPTION_PX + tile_h - 1), (80, 80, 80), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), sheet)


def estimate_command() -> list[str]:
    """
    Return the command that runs ``estimate``.

    Returns
    -------
    list of str
        ``estimate`` from PATH, else this Python's ``-m vspeed_ros.cli.estimate``.

    """
    found = shutil.which('estimate')
    return [found] if found else [sys.executable, '-m', 'vspeed_ros.cli.estimate']


def run_estimate(clip: Path, directory: Path, extra: list[str], overlay: bool) -> dict:
    """
    Run ``estimate`` with its defaults on a clip.

    Parameters
    ----------
    clip : pathlib.Path
        The video.
    directory : pathlib.Path
        ``DIR/<stem>``: gets ``report.json`` (and ``overlay.avi``), and
        ``run.json`` (the command, its wall time, the extra arguments).
    extra : list of str
        Arguments passed through.
    overlay : bool
        Also write the overlay video.

    Returns
    -------
    dict
        The contents of ``run.json``.

    Raises
    ------
    RealError
        If ``estimate`` fails; the message holds its last stderr line.

    """
    directory.mkdir(parents=True, exist_ok=True)
    command = estimate_command() + [str(clip), '--report', str(directory / 'report.json'),
                                    '--force', '--quiet']
    if overlay:
        command += ['--overlay', str(directory / 'overlay.avi')]
    command += extra
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    start = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, env=env)
    wall = time.monotonic() - start
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ['(no output)'])[-1]
        raise RealError(f'estimate failed on {clip} (exit {result.returncode}): {last}')
    run = {'command': command, 'wall_s': wall, 'extra_args': extra}
    (directory / 'run.json').write_text(json.dumps(run, indent=1))
    return run


def load_report(path: Path) -> dict:
    """
    Read an estimate report.

    Parameters
    ----------
    path : pathlib.Path
        ``report.json``.

    Returns
    -------
    dict
        The report.

    Raises
    ------
    RealError
        Missing, not JSON, or not of the report schema
        (:func:`vspeed_ros.core.output.report.validate_report`).

    """
    try:
        report = json.loads(path.read_text())
    except OSError as err:
        raise RealError(f'{path}: cannot read the report ({err.strerror})') from err
    except ValueError as err:
        raise RealError(f'{path}: report is not JSON ({err})') from err
    try:
        validate_report(report)
    except (TypeError, ValueError) as err:
        raise RealError(f'{path}: not an estimate report ({err})') from err
    return report


def percent(x: float) -> str:
    """
    Format a rate as a percentage.

    Parameters
    ----------
    x : float
        Rate in [0, 1] or NaN.

    Returns
    -------
    str
        ``'93.1'`` or ``'-'``.

    """
    return '-' if math.isnan(x) else f'{100 * x:.1f}'


def table(rows: list[tuple[str, str, dict]]) -> str:
    """
    Format the Markdown table.

    Parameters
    ----------
    rows : list of tuple
        ``(clip, method, counts with rates)``.

    Returns
    -------
    str
        The table.

    """
    head = ('clip', 'method', 'frames annotated', 'truth vehicles', 'boxes', 'found',
            'recall %', 'points on vehicles', 'false points', 'ignored points', 'precision %',
            'duplicates', 'id switches')
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join(['---'] * 2 + ['--:'] * 11) + '|']
    for clip, method, r in rows:
        cells = (clip, method, r['frames'], r['vehicles'], r['boxes'], r['found'],
                 percent(r['recall']), r['on_vehicle'], r['false'], r['ignored'],
                 percent(r['precision']), r['duplicates'], r['id_switches'])
        lines.append('| ' + ' | '.join(map(str, cells)) + ' |')
    return '\n'.join(lines)


def targets(counts: dict) -> str:
    """
    Say which targets a result meets.

    Parameters
    ----------
    counts : dict
        Counts with rates.

    Returns
    -------
    str
        ``found >= 90 %: ok, on a vehicle >= 90 %: MISSED``.

    """
    checks = {'found >= 90 %': counts['recall'] >= TARGET_RECALL,
              'points on a vehicle >= 90 %': counts['precision'] >= TARGET_PRECISION}
    return ', '.join(f'{k}: {"ok" if v else "MISSED"}' for k, v in checks.items())


def select_truth(truth_dir: Path, names: list[str]) -> list[Path]:
    """
    Find the truth files to score.

    Parameters
    ----------
    truth_dir : pathlib.Path
        Folder of ``<clip stem>.json``.
    names : list of str
        Clip names (file name, stem or path) or truth files; empty for all.

    Returns
    -------
    list of pathlib.Path
        The truth files.

    Raises
    ------
    RealError
        No truth file for a name, or none at all.

    """
    if not names:
        files = sorted(truth_dir.glob('*.json'))
        if not files:
            raise RealError(f'{truth_dir}: no truth files (<clip stem>.json)')
        return files
    files = []
    for name in names:
        path = Path(name)
        if path.suffix == '.json' and path.is_file():
            files.append(path)
            continue
        candidate = truth_dir / f'{Path(path.name).stem}.json'
        if not candidate.is_file():
            raise RealError(f'{name}: no truth file {candidate}')
        files.append(candidate)
    return files


def main() -> int:
    """
    Run the benchmark.

    Returns
    -------
    int
        0 when every clip was scored (targets met or not), 1 otherwise.

    """
    parser = argparse.ArgumentParser(prog='bench/real.py', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('clips', nargs='*', metavar='CLIP',
                        help='clips to score (file name or stem; default: every truth file)')
    parser.add_argument('--out', type=Path, default=Path('out/real'),
                        help='work directory (default out/real)')
    parser.add_argument('--truth-dir', type=Path, default=TRUTH_DIR,
                        help=f'truth files <clip stem>.json (default {TRUTH_DIR})')
    parser.add_argument('--clips-dir', type=Path, default=CLIPS_DIR,
                        help=f'where the clips are (default {CLIPS_DIR})')
    parser.add_argument('--margin', type=float, default=MARGIN_PX,
                        help='grow boxes and ignore regions by this many px '
                             f'(default {MARGIN_PX:g})')
    parser.add_argument('--reuse', action='store_true',
                        help='score OUT/<stem>/report.json where it exists instead of running')
    parser.add_argument('--report-dir', type=Path, default=None,
                        help='score existing reports DIR/<stem>/report.json; runs nothing')
    parser.add_argument('--extra-args', default='', metavar='ARGS',
                        help='options passed through to estimate, one string '
                             '(e.g. --extra-args="--params p.yaml"); the table says so')
    parser.add_argument('--no-baseline', dest='baseline', action='store_false',
                        help='leave out the MOG2 baseline')
    parser.add_argument('--baseline', dest='baseline', action='store_true',
                        help='score the MOG2 baseline too (default)')
    parser.add_argument('--overlay', action='store_true',
                        help="also write estimate's overlay video OUT/<stem>/overlay.avi")
    parser.set_defaults(baseline=True)
    args = parser.parse_args()
    if args.margin < 0:
        parser.error('--margin must be >= 0')
    extra = shlex.split(args.extra_args)
    try:
        inputs = []
        for path in select_truth(args.truth_dir, args.clips):
            truth = load_truth(path)
            clip = args.clips_dir / truth['clip']
            if not clip.is_file():
                raise RealError(f'{clip} (clip of {path}): no such file')
            inputs.append((path, truth, clip))
    except RealError as err:
        print(f'real: {err}', file=sys.stderr)
        return 1
    rows, package, base, failures, used_extra = [], [], [], 0, set()
    document = {'margin_px': args.margin, 'clips': {}}
    for path, truth, clip in inputs:
        stem = clip.stem
        directory = args.out / stem
        source = (args.report_dir / stem) if args.report_dir else directory
        try:
            if args.report_dir is None and not (args.reuse and (source / 'report.json').is_file()):
                print(f'real: {stem}: estimate {clip.name}', file=sys.stderr)
                run = dict(run_estimate(clip, directory, extra, args.overlay), reused=False)
            else:
                print(f'real: {stem}: scoring {source / "report.json"}', file=sys.stderr)
                run_file = source / 'run.json'
                run = json.loads(run_file.read_text()) if run_file.is_file() else {}
                run['reused'] = True
            report = load_report(source / 'report.json')
        except RealError as err:
            print(f'real: {err}', file=sys.stderr)
            failures += 1
            continue
        if run.get('extra_args'):
            used_extra.add(shlex.join(run['extra_args']))
        if 'wall_s' in run:
            n_frames = report.get('frames') or 0
            when = ' (the earlier run)' if run['reused'] else ''
            print(f'real: {stem}: estimate {n_frames} frames in {run["wall_s"]:.1f} s '
                  f'({n_frames / run["wall_s"]:.1f} frames/s){when}', file=sys.stderr)
        last = max(f['frame'] for f in truth['frames'])
        if report.get('frames') is not None and last >= report['frames']:
            print(f'real: {stem}: warning: frame {last} annotated, the report has '
                  f'{report["frames"]} frames', file=sys.stderr)
        result = score(truth, report['vehicles'], args.margin)
        package.append(result)
        rows.append((stem, 'package + extra args' if run.get('extra_args') else 'package',
                     result))
        entry = {'truth': str(path), 'clip': str(clip), 'run': run,
                 'package': {k: v for k, v in result.items() if k != 'per_frame'},
                 'package_frames': [{k: v for k, v in f.items()
                                     if k in ('frame', 'n_boxes', 'found', 'on_vehicle',
                                              'false', 'ignored', 'duplicates', 'switches')}
                                    for f in result['per_frame']]}
        images = read_frames(clip, {f['frame'] for f in truth['frames']})
        frames_read = f' ({len(images)} frames read)' if len(images) < len(truth['frames']) else ''
        contact_sheet(images, result, f'{clip.name}: package (estimate defaults'
                      f'{", " + shlex.join(run["extra_args"]) if run.get("extra_args") else ""})'
                      f'{frames_read}: found {result["found"]}/{result["boxes"]}, '
                      f'points on {result["on_vehicle"]}, false {result["false"]}',
                      directory / 'contact.png')
        if args.baseline:
            start = time.monotonic()
            tracks = baseline_tracks(clip)
            print(f'real: {stem}: baseline in {time.monotonic() - start:.1f} s', file=sys.stderr)
            result = score(truth, tracks, args.margin)
            base.append(result)
            rows.append((stem, 'baseline', result))
            entry['baseline'] = {k: v for k, v in result.items() if k != 'per_frame'}
            contact_sheet(images, result, f'{clip.name}: MOG2 baseline: found '
                          f'{result["found"]}/{result["boxes"]}, points on '
                          f'{result["on_vehicle"]}, false {result["false"]}',
                          directory / 'contact_baseline.png')
        document['clips'][stem] = entry
    if package:
        rows.append(('overall', 'package', total(package)))
        document['overall'] = {'package': total(package)}
    if base:
        rows.append(('overall', 'baseline', total(base)))
        document['overall']['baseline'] = total(base)
    document['extra_args'] = sorted(used_extra)
    if rows:
        print('estimate: default parameters, no calibration' if not used_extra else
              'estimate: EXTRA ARGUMENTS: ' + '; '.join(sorted(used_extra)))
        print(f'boxes and ignore regions grown by {args.margin:g} px\n')
        print(table(rows))
        print()
        print('targets, package: ' + targets(document['overall']['package']))
        if base:
            print('targets, baseline: ' + targets(document['overall']['baseline']))
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'real.json').write_text(json.dumps(document, indent=1))
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
