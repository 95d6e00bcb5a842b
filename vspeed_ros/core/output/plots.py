"""
Trajectory and speed plots of a report, as PNG files.

Matplotlib figures are made without pyplot (no GUI backend; Agg renders the
PNGs), so plotting works headless and in threads.

* ``trajectory_3d_id<N>.png``: a vehicle's image-space trajectory against the
  frame number in 3D (the seed's figures 17 and 25: u, v and frame);
* ``road_trajectories.png``: every trajectory on the road plane, top-down, in
  metres (pixels without calibration), coloured by speed;
* ``speed_over_time.png``: live speed (what the vehicles table carried) against
  time, one line per vehicle.
"""

from pathlib import Path
from typing import Any, Mapping

from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
import numpy as np

from vspeed_ros.core.output.output_files import atomic_output


def _points(vehicle: Mapping[str, Any], *keys: str) -> list[np.ndarray]:
    traj = vehicle['trajectory']
    return [np.array([np.nan if p[k] is None else p[k] for p in traj], np.float64)
            for k in keys]


def _gaps(frame: np.ndarray) -> np.ndarray:
    # True between two trajectory points whose frames are not consecutive (the
    # gap of a stitched track, where it was never seen).
    return np.diff(frame) > 1


def _speed_range(values: np.ndarray) -> tuple[float, float] | None:
    # 2nd and 98th percentiles of the finite speeds: a track's first frames (the
    # filter's two-point start in the far field) can be ten times the rest and
    # must not flatten every other vehicle into one colour or one line.
    finite = values[np.isfinite(values)]
    if not finite.size:
        return None
    low, high = np.percentile(finite, [2.0, 98.0])
    return float(low), max(float(high), float(low) + 1e-6)


def _broken_at_gaps(frame: np.ndarray, *series: np.ndarray) -> list[np.ndarray]:
    # A NaN at each gap breaks a line there instead of drawing a straight one across it.
    cut = np.flatnonzero(_gaps(frame)) + 1
    return [np.insert(values, cut, np.nan) for values in (frame, *series)]


def road_segments(vehicle: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """
    Return a vehicle's road trajectory as line segments between consecutive frames.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle.

    Returns
    -------
    segments : numpy.ndarray
        ``(M, 2, 2)`` segments ``[[x_k, y_k], [x_k+1, y_k+1]]`` for every pair
        of consecutive frames (none across a gap of a stitched track).
    speeds : numpy.ndarray
        ``(M,)`` live speed in m/s (px/s) at each segment's end.

    """
    frame, x, y, speed = _points(vehicle, 'frame', 'x', 'y', 'speed_mps')
    pts = np.stack([x, y], axis=1)
    consecutive = ~_gaps(frame)
    segments = np.stack([pts[:-1], pts[1:]], axis=1)[consecutive]
    return segments.reshape(-1, 2, 2), speed[1:][consecutive]


def _speed_units(report: Mapping[str, Any]) -> tuple[bool, float, str]:
    # Image-space reports (no calibration) stay in px/s; road speeds go m/s -> km/h (x 3.6).
    px = report.get('units') == 'px'
    factor, unit = (1.0, 'px/s') if px else (3.6, 'km/h')
    return px, factor, unit


def _save(fig: Figure, path: str | Path, overwrite: bool) -> Path:
    # Rendered to a temporary PNG and renamed: never a half-written plot.
    with atomic_output(path, overwrite) as tmp:
        fig.savefig(tmp, dpi=100, format='png')
    return Path(path)


def plot_trajectory_3d(vehicle: Mapping[str, Any], path: str | Path, *,
                       overwrite: bool = False) -> Path:
    """
    Plot one vehicle's image trajectory against the frame number in 3D.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle.
    path : str or pathlib.Path
        PNG to write (atomically: temporary file, then rename).
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    frame, u, v = _broken_at_gaps(*_points(vehicle, 'frame', 'u', 'v'))
    fig = Figure(figsize=(6, 5))
    ax = fig.add_subplot(projection='3d')
    ax.plot(u, frame, v, marker='.', markersize=3)
    ax.set_xlabel('u [px]')
    ax.set_ylabel('frame')
    ax.set_zlabel('v [px]')
    ax.invert_zaxis()   # image v grows downwards
    ax.set_title(f'vehicle {vehicle["id"]}: image trajectory')
    return _save(fig, path, overwrite)


def plot_road_trajectories(report: Mapping[str, Any], path: str | Path, *,
                           overwrite: bool = False) -> Path:
    """
    Plot every trajectory on the road plane, top-down, coloured by speed.

    Parameters
    ----------
    report : mapping
        A report.
    path : str or pathlib.Path
        PNG to write (atomically: temporary file, then rename).
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    px, factor, unit = _speed_units(report)
    fig = Figure(figsize=(10, 5))
    ax = fig.add_subplot()
    segments, speeds = [], []
    for vehicle in report['vehicles']:
        vehicle_segments, vehicle_speeds = road_segments(vehicle)
        segments.extend(vehicle_segments)
        speeds.extend(vehicle_speeds * factor)
        x, y = _points(vehicle, 'x', 'y')
        if len(x):
            ax.annotate(str(vehicle['id']), (x[-1], y[-1]), fontsize=8)
    if segments:
        lines = LineCollection(segments, cmap='viridis', linewidths=2)
        values = np.asarray(speeds, np.float64)
        lines.set_array(np.nan_to_num(values))
        colour_range = _speed_range(values)
        if colour_range is not None:
            lines.set_clim(*colour_range)
        ax.add_collection(lines)
        fig.colorbar(lines, ax=ax, label=f'speed [{unit}]')
        ax.autoscale()
    ax.set_aspect('equal', adjustable='datalim')
    if px:
        ax.invert_yaxis()
    length = 'px' if px else 'm'
    ax.set_xlabel(f'x [{length}]')
    ax.set_ylabel(f'y [{length}]')
    ax.set_title('trajectories on the road' + (' (image space)' if px else ''))
    return _save(fig, path, overwrite)


def plot_speed_over_time(report: Mapping[str, Any], path: str | Path, *,
                         overwrite: bool = False) -> Path:
    """
    Plot each vehicle's live speed against time.

    Parameters
    ----------
    report : mapping
        A report.
    path : str or pathlib.Path
        PNG to write (atomically: temporary file, then rename).
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    _, factor, unit = _speed_units(report)
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    shown = []
    for vehicle in report['vehicles']:
        _, t, s = _broken_at_gaps(*_points(vehicle, 'frame', 't', 'speed_mps'))
        ax.plot(t, s * factor, label=f'id {vehicle["id"]}')
        shown.append(s * factor)
    if report['vehicles']:
        ax.legend(fontsize=7, ncol=2)
    speed_range = _speed_range(np.concatenate(shown) if shown else np.zeros(0))
    if speed_range is not None:
        ax.set_ylim(0.0, 1.2 * speed_range[1])
    ax.set_xlabel('time [s]')
    ax.set_ylabel(f'speed [{unit}]')
    ax.grid(True, alpha=0.3)
    return _save(fig, path, overwrite)


def write_plots(report: Mapping[str, Any], folder: str | Path, *,
                overwrite: bool = False) -> list[Path]:
    """
    Write every plot of a report into a folder.

    Parameters
    ----------
    report : mapping
        A report.
    folder : str or pathlib.Path
        Output folder; created when missing.
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    list of pathlib.Path
        The PNG files written.

    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [plot_road_trajectories(report, folder / 'road_trajectories.png',
                                    overwrite=overwrite),
             plot_speed_over_time(report, folder / 'speed_over_time.png', overwrite=overwrite)]
    for vehicle in report['vehicles']:
        paths.append(plot_trajectory_3d(vehicle, folder / f'trajectory_3d_id{vehicle["id"]}.png',
                                        overwrite=overwrite))
    return paths
