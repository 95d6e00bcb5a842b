"""
Command-line calibration: intrinsics from a chessboard, the road plane, a visual check.

::

    calibrate intrinsics --images 'DIR/*.jpg' --board 9x6 --square 0.025 -o camera.yaml
    calibrate road --intrinsics camera.yaml --points points.csv -o road.yaml
    calibrate road --points points.csv --size 640x480 -o road.yaml     # f and pose too
    calibrate auto clip.mp4 --lane-width 3.5 -o road.yaml              # from the traffic
    calibrate check road.yaml --image frame.png -o check.png
    calibrate page clip.mp4 --intrinsics camera.yaml    # click points on a local web page
"""

import argparse
import csv
import glob
import math
from pathlib import Path
import sys

import cv2
import numpy as np
from vspeed_ros.cli.common import run_reporting_errors
from vspeed_ros.core.camera.auto_calibration import (AutoCalibrationError, calibrate_from_traffic,
                                                     MIN_TRACKS, MIN_VEHICLES, observe_traffic)
from vspeed_ros.core.camera.calibration import (Calibration, calibration_from_dict,
                                                check_image_size, ground_calibration_dict,
                                                Intrinsics, intrinsics_to_dict, load_calibration,
                                                load_intrinsics, save_calibration, save_intrinsics)
from vspeed_ros.core.camera.chessboard import calibrate_chessboard, parse_board
from vspeed_ros.core.camera.road_grid import draw_road_grid
from vspeed_ros.core.camera.self_calibration import camera_geometry, DEFAULT_NOISE_PX
from vspeed_ros.core.intake.sources import SourceError, VideoFileSource

PROG = 'calibrate'


def _progress(text: str) -> None:
    """
    Print a progress line on stderr.

    Parameters
    ----------
    text : str
        The line.

    """
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


def _parse_size(text: str) -> tuple:
    """
    Parse ``WIDTHxHEIGHT``.

    Parameters
    ----------
    text : str
        Such as ``640x480``.

    Returns
    -------
    tuple of int
        ``(width, height)``.

    Raises
    ------
    ValueError
        If malformed or not positive.

    """
    try:
        width, height = (int(p) for p in text.lower().split('x'))
    except ValueError as err:
        raise ValueError(f'--size: expected WIDTHxHEIGHT such as 640x480, got {text!r}') \
            from err
    if width <= 0 or height <= 0:
        raise ValueError(f'--size: must be positive, got {text!r}')
    return width, height


def read_points_csv(path: str) -> tuple:
    """
    Read ground points from a CSV of ``u,v,x,y`` rows.

    A first row that is not numeric is taken as a header; empty lines and
    lines starting with ``#`` are skipped.

    Parameters
    ----------
    path : str
        CSV file.

    Returns
    -------
    tuple of numpy.ndarray
        ``(pixels, world)``, ``(N, 2)`` each.

    Raises
    ------
    ValueError
        Naming the file and line of a malformed row.

    """
    rows = []
    try:
        with open(path, newline='', encoding='utf-8') as stream:
            for number, row in enumerate(csv.reader(stream), start=1):
                cells = [c.strip() for c in row]
                if not cells or not any(cells) or cells[0].startswith('#'):
                    continue
                try:
                    values = [float(c) for c in cells]
                except ValueError as err:
                    if not rows and number == 1:
                        continue  # header
                    raise ValueError(f'{path}: line {number}: not a number ({err})') from err
                if len(values) != 4:
                    raise ValueError(f'{path}: line {number}: expected 4 values u,v,x,y, '
                                     f'got {len(values)}')
                rows.append(values)
    except UnicodeDecodeError as err:
        raise ValueError(f'{path}: cannot read (not UTF-8 text: byte {err.start})') from err
    except OSError as err:
        raise ValueError(f'{path}: cannot read ({err.strerror})') from err
    data = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return data[:, :2], data[:, 2:]


def _parse_reference(text: str) -> dict:
    """
    Parse ``--reference u1,v1,u2,v2,meters``.

    Parameters
    ----------
    text : str
        Five comma-separated numbers.

    Returns
    -------
    dict
        A ``reference_distance`` block.

    Raises
    ------
    ValueError
        If there are not five numbers.

    """
    try:
        values = [float(p) for p in text.split(',')]
    except ValueError as err:
        raise ValueError(f'--reference: expected u1,v1,u2,v2,meters, got {text!r}') from err
    if len(values) != 5:
        raise ValueError(f'--reference: expected 5 values u1,v1,u2,v2,meters, got {text!r}')
    return {'pixels': [values[0:2], values[2:4]], 'meters': values[4]}


def require_positive(value: float, message: str) -> None:
    """
    Refuse a command-line number that is not finite and positive.

    Parameters
    ----------
    value : float
        The number given.
    message : str
        The error to raise, naming the option.

    Raises
    ------
    ValueError
        With ``message`` unless ``value`` is finite and > 0.

    """
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(message)


def _write_image(path: str, image: np.ndarray) -> None:
    """
    Write an image file, or refuse with a message naming it.

    Parameters
    ----------
    path : str
        Output file (its suffix picks the format).
    image : numpy.ndarray
        BGR image.

    Raises
    ------
    ValueError
        When OpenCV cannot write it.

    """
    if not cv2.imwrite(path, image):
        raise ValueError(f'{path}: cannot write the image')


def _read_frame(path: str) -> np.ndarray:
    """
    Read an image, or the first frame of a video.

    Parameters
    ----------
    path : str
        Image or video file.

    Returns
    -------
    numpy.ndarray
        BGR image.

    Raises
    ------
    ValueError
        If nothing can be read.

    """
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        # A video is decoded in a child process: a bad file cannot crash this one.
        try:
            source = VideoFileSource(path, end_frame=1)
            frame = next(iter(source), None)
        except SourceError as err:
            raise ValueError(f'{path}: not a readable image or video ({err})') from err
        if frame is None:
            raise ValueError(f'{path}: not a readable image or video ({source.last_error})')
        image = frame.image
    return image


def cmd_intrinsics(args: argparse.Namespace) -> int:
    """
    Run ``calibrate intrinsics``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status.

    """
    paths = sorted({p for pattern in args.images for p in
                    (glob.glob(str(Path(pattern) / '*')) if Path(pattern).is_dir()
                     else glob.glob(pattern))})
    if not paths:
        raise ValueError(f'--images: no file matches {" ".join(args.images)}')
    board = parse_board(args.board)
    result = calibrate_chessboard(paths, board, args.square, rational=args.rational,
                                  progress=_progress)
    intrinsics = Intrinsics(result.camera_matrix, result.dist_coeffs,
                            result.distortion_model, result.width, result.height,
                            args.name)
    save_intrinsics(intrinsics, args.output)
    K = result.camera_matrix
    print(f'RMS reprojection error: {result.rms_px:.4f} px '
          f'({len(result.per_image_px)} images used, {len(result.rejected)} rejected)')
    print(f'fx={K[0, 0]:.3f} fy={K[1, 1]:.3f} cx={K[0, 2]:.3f} cy={K[1, 2]:.3f} '
          f'{result.distortion_model}: {np.array2string(result.dist_coeffs, precision=5)}')
    for name, error in result.per_image_px.items():
        print(f'  {name}: {error:.4f} px')
    for name, reason in result.rejected.items():
        print(f'  rejected {name}: {reason}')
    print(f'wrote {args.output}')
    return 0


def _print_camera(cal: Calibration) -> None:
    """
    Print where the camera of a calibration stands: position, height, pitch, horizon.

    Parameters
    ----------
    cal : Calibration
        A calibration with a camera model.

    """
    camera = cal.camera
    g = camera_geometry(camera.K, camera.R, camera.t)
    c = camera.camera_center
    block = cal.self_calibration or {}
    if 'focal_px' in block:
        print(f'focal length {camera.K[0, 0]:.2f} +- {block["focal_sigma_px"]:.2f} px '
              f'(principal point at the image centre ({camera.K[0, 2]:.1f}, '
              f'{camera.K[1, 2]:.1f}), square pixels, no distortion; +- is one standard '
              f'deviation for {block["noise_px"]:.2g} px of point noise)')
    height = f'{g.height_m:.3f}'
    pitch = f'{g.pitch_deg:.2f}'
    if 'height_sigma_m' in block:
        height += f' +- {block["height_sigma_m"]:.3f}'
        pitch += f' +- {block["pitch_sigma_deg"]:.2f}'
    print(f'camera at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m: height {height} m, pitch '
          f'{pitch} deg below the horizon, roll {g.roll_deg:.2f} deg, horizon at row '
          f'{g.horizon_v:.1f} (column {camera.K[0, 2]:.1f})')


def cmd_road(args: argparse.Namespace) -> int:
    """
    Run ``calibrate road``.

    Without ``--intrinsics`` the focal length and pose are solved from the
    points (:func:`vspeed_ros.core.camera.self_calibration.self_calibrate`); the
    plane-only homography is kept only when the view leaves the focal length
    unobservable (or with ``--plane-only``).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status.

    """
    pixels, world = read_points_csv(args.points)
    intrinsics, size = None, None
    if args.intrinsics:
        intrinsics = load_intrinsics(args.intrinsics)
    elif args.size:
        size = _parse_size(args.size)
    elif args.image:
        height, width = _read_frame(args.image).shape[:2]
        size = (width, height)
    else:
        raise ValueError('--size: the image size is needed without --intrinsics '
                         '(give --size WxH or --image frame.png)')
    require_positive(args.noise, f'--noise: must be a positive number of pixels, got {args.noise}')
    reference = _parse_reference(args.reference) if args.reference else None
    try:
        d, unobservable = ground_calibration_dict(
            pixels, world, intrinsics=intrinsics, size=size, reference=reference,
            camera_name=args.name, self_calibrate=not args.plane_only, noise_px=args.noise)
        cal = calibration_from_dict(d)
    except ValueError as err:
        raise ValueError(f'{args.points}: {err}') from err
    origin = ' (focal length and pose solved from the ground points)' \
        if cal.self_calibration is not None else ''
    print(f'mode: {cal.mode}{origin}, RMS reprojection error '
          f'{cal.reprojection_error_px:.4f} px')
    for i, (p, w, e) in enumerate(zip(pixels, world, cal.point_errors_px)):
        print(f'  point {i}: pixel ({p[0]:.2f}, {p[1]:.2f}) road ({w[0]:.3f}, {w[1]:.3f}) '
              f'error {e:.4f} px')
    if unobservable is not None:
        print(f'focal length unobservable: {unobservable}; kept the plane-only homography '
              f'(road plane only: estimate measures vehicles on the road plane, with a '
              f'warning)')
    if cal.camera is not None:
        _print_camera(cal)
    if cal.reference is not None:
        print(f'reference distance: ctod = {cal.scale:.6f}')
    save_calibration(cal, args.output)
    print(f'wrote {args.output}')
    return 0


def _video_frames(path: str, capture: cv2.VideoCapture):
    """
    Yield the frames of an open video.

    Parameters
    ----------
    path : str
        The video (for messages).
    capture : cv2.VideoCapture
        The open capture.

    Yields
    ------
    numpy.ndarray
        BGR frames.

    """
    while True:
        ok, image = capture.read()
        if not ok:
            return
        yield image


def _auto_cue(args: argparse.Namespace) -> dict:
    """
    Return the scale cue of ``calibrate auto``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    dict
        ``{'lane_width_m': M}``, ``{'reference': pixels, 'meters': M}`` or
        ``{'vehicle_length_m': M}``.

    Raises
    ------
    ValueError
        Unless exactly one cue is given, with a positive length.

    """
    given = [name for name in ('lane_width', 'reference', 'vehicle_length')
             if getattr(args, name) is not None]
    if len(given) != 1:
        raise ValueError('calibrate auto: give exactly one scale cue: --lane-width M, '
                         '--reference u1,v1,u2,v2,METERS or --vehicle-length M (got '
                         f'{len(given)})')
    if args.reference is not None:
        block = _parse_reference(args.reference)
        require_positive(block['meters'],
                         f'--reference: the distance must be positive, got {block["meters"]}')
        return {'reference': block['pixels'], 'meters': block['meters']}
    name = given[0]
    value = getattr(args, name)
    require_positive(value, f'--{name.replace("_", "-")}: must be a positive length in '
                     f'metres, got {value}')
    return {f'{name}_m': float(value)}


def cmd_auto(args: argparse.Namespace) -> int:
    """
    Run ``calibrate auto``: the camera from the traffic of a video and one scale cue.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status.

    """
    cue = _auto_cue(args)
    require_positive(args.seconds, f'--seconds: must be positive, got {args.seconds}')
    if not Path(args.video).is_file():
        raise ValueError(f'{args.video}: no such file')
    capture = cv2.VideoCapture(args.video)
    if not capture.isOpened():
        raise ValueError(f'{args.video}: not a readable video')
    fps = args.fps or capture.get(cv2.CAP_PROP_FPS)
    if not fps or not math.isfinite(fps) or fps <= 0:
        capture.release()
        raise ValueError(f'{args.video}: the video has no frame rate (give --fps)')
    _progress(f'{args.video}: tracking the traffic (up to {args.seconds:g} s at {fps:g} fps)')
    try:
        obs = observe_traffic(_video_frames(args.video, capture), fps,
                              max_seconds=args.seconds, progress=_progress,
                              vehicle_regions='vehicle_length_m' in cue)
        found = calibrate_from_traffic(obs, cue, progress=_progress,
                                       correct_distortion=args.distortion == 'auto')
    except AutoCalibrationError as err:
        raise ValueError(f'{args.video}: {err}') from err
    finally:
        capture.release()
    camera = found.camera
    g = camera_geometry(camera.K, camera.R, camera.t)
    height_sigma = g.height_m * found.focal_sigma_px / camera.K[0, 0]
    block = {'method': 'auto', 'principal_point': 'image_centre',
             'cue': {k: (v if not isinstance(v, float) else round(v, 6))
                     for k, v in found.scale_cue.items()},
             'focal_px': round(float(camera.K[0, 0]), 6),
             'focal_sigma_px': round(found.focal_sigma_px, 6),
             'height_m': round(g.height_m, 6),
             'pitch_deg': round(g.pitch_deg, 6),
             'pitch_sigma_deg': round(found.pitch_sigma_deg, 6),
             'vanishing_points': {name: [round(float(c), 9) for c in vp / np.linalg.norm(vp)]
                                  for name, vp in (('motion', found.vp1),
                                                   ('across', found.vp2),
                                                   ('vertical', found.vp3))},
             'residuals': {'motion_tracks_rms_deg': round(found.vp1_rms_deg, 6),
                           'edges_rms_deg': round(found.edges_rms_deg, 6)},
             'distortion': {'estimate': args.distortion,
                            'k1': round(found.distortion.get('k1', 0.0), 6),
                            'residual_ratio': round(found.distortion.get('residual_ratio',
                                                                         1.0), 4),
                            'applied': bool(found.distortion.get('applied', False)),
                            **({'evidence': found.distortion['evidence'],
                                'road_lines': int(found.distortion['road_lines']),
                                'lines_ratio': round(found.distortion['lines_ratio'], 4),
                                'reason': found.distortion['reason']}
                               if 'reason' in found.distortion else {})},
             'tracks': found.n_tracks, 'edge_segments': found.n_segments,
             'seconds': round(found.seconds, 3)}
    dist = np.zeros(5)
    dist[:len(camera.dist)] = camera.dist[:5]
    d = intrinsics_to_dict(Intrinsics(camera.K, dist, 'plumb_bob', camera.width,
                                      camera.height, args.name or ''))
    if not args.name:
        d.pop('camera_name')
    d['extrinsics'] = {'rotation': {'rows': 3, 'cols': 3,
                                    'data': [float(v) for v in camera.R.ravel()]},
                       'translation': [float(v) for v in camera.t]}
    if 'reference' in cue:
        d['reference_distance'] = {'pixels': cue['reference'], 'meters': cue['meters']}
    d['self_calibration'] = block
    cal = calibration_from_dict(d)
    vp1 = found.vp1
    where = f'({vp1[0] / vp1[2]:.1f}, {vp1[1] / vp1[2]:.1f})' if abs(vp1[2]) > 1e-12 \
        else 'at infinity'
    print(f'mode: {cal.mode}; {found.seconds:.1f} s of footage: motion vanishing point '
          f'{where} from {found.n_tracks} straight tracks (RMS {found.vp1_rms_deg:.2f} deg), '
          f'second and vertical vanishing points from {found.n_segments} vehicle edges (RMS '
          f'{found.edges_rms_deg:.2f} deg)')
    print(f'focal length {camera.K[0, 0]:.1f} +- {found.focal_sigma_px:.1f} px (principal '
          f'point at the image centre, square pixels; +- from the two halves of the footage '
          f'solved apart)')
    dist_found = found.distortion
    if args.distortion == 'off':
        print('radial distortion not estimated (--distortion off): the camera is written '
              'without lens distortion')
    elif dist_found.get('applied'):
        print(f'radial distortion k1 {dist_found["k1"]:.4f} (plumb_bob, from the '
              f'{dist_found.get("evidence", "tracks")}: {dist_found.get("reason", "")})')
    else:
        print(f'no lens distortion applied (k1 = 0): {dist_found.get("reason", "")}')
    c = camera.camera_center
    print(f'camera at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m: height {g.height_m:.2f} +- '
          f'{height_sigma:.2f} m, pitch {g.pitch_deg:.2f} +- {found.pitch_sigma_deg:.2f} deg '
          f'below the horizon, roll {g.roll_deg:.2f} deg, horizon at row {g.horizon_v:.1f}')
    print(f'scale: {", ".join(f"{k} {v}" for k, v in found.scale_cue.items() if k != "reference")}'
          f'; road frame: y along the traffic, x across the road, z up')
    save_calibration(cal, args.output)
    print(f'wrote {args.output}')
    check = args.check or str(Path(args.output).with_suffix('.png'))
    spacing = args.spacing or cue.get('lane_width_m', 2.0)
    picture = draw_road_grid(obs.background, cal.mapping, spacing=spacing,
                             label_every=1 if 'lane_width_m' in cue else 5,
                             reference=cal.reference)
    _write_image(check, picture)
    print(f'wrote {check} (the road grid over the background: it must follow the lane lines)')
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """
    Run ``calibrate check``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status.

    """
    cal = load_calibration(args.calibration)
    frame = _read_frame(args.image)
    try:
        check_image_size(cal, frame.shape[1], frame.shape[0])
    except ValueError as err:
        raise ValueError(f'{args.image}: {err}') from err
    out = draw_road_grid(frame, cal.mapping, spacing=args.spacing,
                         ground_pixels=cal.ground_pixels, ground_world=cal.ground_world,
                         reference=cal.reference)
    _write_image(args.output, out)
    error = cal.reprojection_error_px
    print(f'mode: {cal.mode}' + ('' if error is None else f', RMS {error:.4f} px')
          + f'; wrote {args.output}')
    return 0


def build_parser() -> argparse.ArgumentParser:
    """
    Build the argument parser.

    Returns
    -------
    argparse.ArgumentParser
        Parser with the ``intrinsics``, ``road``, ``auto``, ``check`` and ``page``
        sub-commands.

    """
    parser = argparse.ArgumentParser(
        prog=PROG, description='Calibrate a traffic camera: intrinsics from chessboard '
        'photos, the road plane from ground points or from the traffic, and a visual check.')

    sub = parser.add_subparsers(dest='command', required=True)

    p = sub.add_parser('intrinsics', help='intrinsics from chessboard photographs',
                       description='Detect a chessboard in each image (sub-pixel corners), '
                       'fit K and the distortion, write a ROS camera_calibration YAML.')
    p.add_argument('--images', nargs='+', required=True,
                   help="image glob(s) or directories, e.g. 'calib/*.jpg' (quote the glob)")
    p.add_argument('--board', required=True, help='inner corners COLSxROWS, e.g. 9x6')
    p.add_argument('--square', type=float, default=0.025,
                   help='square side in metres (default 0.025; does not change K)')
    p.add_argument('--rational', action='store_true',
                   help='fit the 8-coefficient rational_polynomial model')
    p.add_argument('--name', default='camera', help='camera_name written to the file')
    p.add_argument('-o', '--output', required=True, help='output YAML (camera.yaml)')
    p.set_defaults(func=cmd_intrinsics)

    p = sub.add_parser('road', help='locate the road plane from ground points',
                       description='Solve the camera pose (with --intrinsics), or the focal '
                       'length and the pose (without: principal point at the image centre, '
                       'square pixels, no distortion) from measured ground points, write '
                       'road.yaml. A view that leaves the focal length unobservable (near '
                       'top-down) keeps a plane homography (road plane only).')
    p.add_argument('--points', required=True,
                   help='CSV of u,v,x,y rows: pixel and road position in metres (>= 4, '
                   'spread over the road, not on one line)')
    p.add_argument('--intrinsics', help='camera.yaml from "calibrate intrinsics" '
                   '(omit to solve the focal length from the points)')
    p.add_argument('--size', help='image size WxH (needed without --intrinsics)')
    p.add_argument('--image', help='a frame of the camera, to take the image size from')
    p.add_argument('--reference', help='u1,v1,u2,v2,meters: two road pixels and their '
                   'measured distance; rescales road coordinates by ctod')
    p.add_argument('--plane-only', action='store_true',
                   help='without --intrinsics, keep the plane homography (no focal length, '
                   'no heights) instead of solving the camera')
    p.add_argument('--noise', type=float, default=DEFAULT_NOISE_PX,
                   help='pixel noise of the clicked points, for the printed uncertainties '
                   f'(default {DEFAULT_NOISE_PX}; the residuals are used when larger)')
    p.add_argument('--name', help='camera_name written to the file')
    p.add_argument('-o', '--output', required=True, help='output YAML (road.yaml)')
    p.set_defaults(func=cmd_road)

    p = sub.add_parser('auto', help='the camera from the traffic of a video and one scale cue',
                       description='Find the camera from the traffic: the vanishing point of '
                       "the vehicles' motion (tracked features), the second and vertical "
                       'ones from the edges of the moving vehicles, the principal point at '
                       'the image centre (Dubska et al. 2014, Sochor et al. 2017); the scale '
                       'from one cue. Writes road.yaml (mode auto) and the check picture. '
                       f'Needs at least {MIN_TRACKS} straight vehicle tracks on a straight '
                       'road (typically 10-30 s of traffic).')
    p.add_argument('video', help='video file of the camera (a straight stretch of road)')
    cue = p.add_argument_group('scale cue (exactly one)')
    cue.add_argument('--lane-width', type=float, metavar='M',
                     help='lane width in metres (measured between the lane markings)')
    cue.add_argument('--reference', metavar='u1,v1,u2,v2,METERS',
                     help='two road pixels and their measured distance')
    cue.add_argument('--vehicle-length', type=float, metavar='M',
                     help='mean length of the cars seen, metres (each vehicle seen whole '
                     'is fitted with a box on the road; the median vehicle is taken for it, '
                     f'so vans and trucks in a minority do not pull it; needs {MIN_VEHICLES} '
                     'or more vehicles)')
    p.add_argument('--seconds', type=float, default=60.0,
                   help='longest stretch of footage used, from the start (default 60)')
    p.add_argument('--fps', type=float, help='frame rate, when the video has none')
    p.add_argument('--distortion', choices=['auto', 'off'], default='auto',
                   help='radial lens distortion: auto (default) estimates one coefficient '
                   "from the tracks' curvature and keeps it when it straightens them; off "
                   'writes a camera without distortion (for a lens known to be '
                   'distortion-free, or when a curved road would be taken for distortion)')
    p.add_argument('--check', help='check picture (default: the output with .png)')
    p.add_argument('--spacing', type=float,
                   help='grid spacing of the check picture, metres (default: the lane width, '
                   'else 2)')
    p.add_argument('--name', help='camera_name written to the file')
    p.add_argument('-o', '--output', required=True, help='output YAML (road.yaml)')
    p.set_defaults(func=cmd_auto)

    p = sub.add_parser('check', help='draw the road grid over a frame',
                       description='Draw the road grid (every metre, labelled every 5 m), '
                       'the ground points (circle: clicked, cross: re-projected) and the '
                       'reference distance over a frame.')
    p.add_argument('calibration', help='calibration YAML (road.yaml)')
    p.add_argument('--image', required=True, help='a frame (image, or a video: first frame)')
    p.add_argument('--spacing', type=float, default=1.0, help='grid spacing in metres')
    p.add_argument('-o', '--output', required=True, help='output image (check.png)')
    p.set_defaults(func=cmd_check)

    # Imported here: calibrate_page imports this module (read_points_csv).
    from vspeed_ros.cli.calibrate_page import add_page_parser
    add_page_parser(sub)
    return parser


def main(argv: list | None = None) -> int:
    """
    Run the ``calibrate`` command.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 on bad input (one-line message on stderr).

    """
    args = build_parser().parse_args(argv)
    return run_reporting_errors(PROG, lambda: args.func(args), (ValueError,), 1)


if __name__ == '__main__':
    sys.exit(main())
