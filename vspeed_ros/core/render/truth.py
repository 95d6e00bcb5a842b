"""
Ground truth of a rendered scene: per vehicle per frame, per vehicle, files.

The silhouette of a vehicle is the convex hull of its projected box corners
(exact for one box under a pinhole). Its part inside the image gives the
image box and centroid; ``inside_fraction`` is that part's share of the
silhouette's area, ``visible_fraction`` the share also not hidden by nearer
vehicles (counted on a per-pixel label image drawn in painter's order).
A vehicle is *fully visible* in a frame when its whole silhouette is inside
the image (occlusion by another vehicle does not count): its truth speed
is the mean of its instantaneous speeds over those frames, which for a
constant acceleration is also its distance over time there.
"""

import csv
from dataclasses import asdict, dataclass
import json
from pathlib import Path

import cv2
import numpy as np

from vspeed_ros.core.render.scene import Scene


@dataclass(frozen=True)
class VehicleFrameTruth:
    """
    One vehicle in one frame.

    Attributes
    ----------
    id : int
        Vehicle id.
    frame : int
        0-based frame index.
    t : float
        Frame time, seconds.
    x, y : float
        Road position of the footprint centre, metres.
    speed_mps : float
        Instantaneous speed, m/s.
    ground_uv : tuple of float
        Image position of the footprint centre ``(x, y, 0)``, pixels.
    centroid_uv : tuple of float
        Area centroid of the silhouette part inside the image, pixels.
    bbox : tuple of float
        ``(x0, y0, w, h)`` image box of that part, pixels.
    inside_fraction : float
        Share of the silhouette inside the image, 0..1.
    visible_fraction : float
        Share inside the image and not hidden by a nearer vehicle, 0..1.
    fully_visible : bool
        The whole silhouette is inside the image.

    """

    id: int  # noqa: A003 - the truth-file key
    frame: int
    t: float
    x: float
    y: float
    speed_mps: float
    ground_uv: tuple
    centroid_uv: tuple
    bbox: tuple
    inside_fraction: float
    visible_fraction: float
    fully_visible: bool


@dataclass(frozen=True)
class FrameTruth:
    """
    Ground truth of one frame.

    Attributes
    ----------
    frame : int
        0-based frame index.
    t : float
        Frame time, seconds.
    shake_px : tuple of float
        Camera-shake image translation ``(du, dv)`` of this frame (included
        in every image position).
    vehicles : tuple of VehicleFrameTruth
        The vehicles with any part inside the image.

    """

    frame: int
    t: float
    shake_px: tuple
    vehicles: tuple


def frame_truth(index: int, t: float, projected: list, width: int, height: int,
                ground_uv: dict, shake: tuple = (0.0, 0.0)) -> FrameTruth:
    """
    Measure the truth of one frame from its projected vehicles.

    Parameters
    ----------
    index : int
        Frame index.
    t : float
        Frame time in seconds.
    projected : list of ProjectedVehicle
        The vehicles drawn in the frame (at the frame time).
    width, height : int
        Image size.
    ground_uv : dict
        Vehicle id -> projected footprint centre ``(u, v)``.
    shake : tuple of float
        Image translation of the frame, added to every image position.

    Returns
    -------
    FrameTruth
        The frame's truth.

    """
    du, dv = shake
    # The image's area in pixel coordinates (pixel centres at integers).
    image_rect = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5],
                           [-0.5, height - 0.5]], dtype=np.float32)
    order = sorted(projected, key=lambda p: -p.depth)
    labels = np.zeros((height, width), dtype=np.int32)
    for label, item in enumerate(order, start=1):
        hull = np.round((item.hull + (du, dv)) * 16.0).astype(np.int32)
        cv2.fillConvexPoly(labels, hull, label, cv2.LINE_8, 4)
    counts = np.bincount(labels.ravel(), minlength=len(order) + 1)
    records = []
    for label, item in enumerate(order, start=1):
        hull = (item.hull + (du, dv)).astype(np.float32)
        area = float(cv2.contourArea(hull))
        inter_area, inter = cv2.intersectConvexConvex(hull, image_rect)
        if area <= 0.0 or inter is None or inter_area <= 0.0:
            continue
        inter = inter.reshape(-1, 2).astype(np.float64)
        moments = cv2.moments(inter.astype(np.float32))
        if moments['m00'] > 0.0:
            centroid = (moments['m10'] / moments['m00'], moments['m01'] / moments['m00'])
        else:
            centroid = tuple(inter.mean(axis=0))
        lo, hi = inter.min(axis=0), inter.max(axis=0)
        inside = min(1.0, inter_area / area)
        hull_lo, hull_hi = hull.min(axis=0), hull.max(axis=0)
        fully = bool(hull_lo[0] >= -0.5 and hull_lo[1] >= -0.5
                     and hull_hi[0] <= width - 0.5 and hull_hi[1] <= height - 0.5)
        if fully:
            inside = 1.0
        visible = min(inside, counts[label] / area)
        u, v = ground_uv[item.vehicle.id]
        records.append(VehicleFrameTruth(
            id=item.vehicle.id, frame=index, t=t, x=item.state.x, y=item.state.y,
            speed_mps=item.state.speed, ground_uv=(u + du, v + dv),
            centroid_uv=(float(centroid[0]), float(centroid[1])),
            bbox=(float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1])),
            inside_fraction=float(inside), visible_fraction=float(visible),
            fully_visible=fully))
    records.sort(key=lambda r: r.id)
    return FrameTruth(frame=index, t=t, shake_px=(float(du), float(dv)),
                      vehicles=tuple(records))


class TruthRecorder:
    """
    Collect per-frame truth and summarise it per vehicle.

    Parameters
    ----------
    scene : Scene
        The scene being rendered.

    """

    def __init__(self, scene: Scene) -> None:
        self._scene = scene
        self._frames: dict = {v.id: [] for v in scene.vehicles}

    def add(self, truth: FrameTruth) -> None:
        """
        Record one frame.

        Parameters
        ----------
        truth : FrameTruth
            The frame's truth.

        """
        for record in truth.vehicles:
            self._frames[record.id].append(record)

    def vehicle_summary(self) -> list:
        """
        One summary per vehicle seen in the recorded frames.

        Returns
        -------
        list of dict
            ``id, direction, lane, kind, heading_deg, speed_mps, speed_kmh``
            (mean over fully visible frames; NaN-free: vehicles never fully
            visible get ``null`` speeds), ``first_frame, last_frame`` (any
            part visible), ``first_full_frame, last_full_frame, n_full_frames``.

        """
        summaries = []
        for vehicle in self._scene.vehicles:
            records = self._frames[vehicle.id]
            if not records:
                continue
            full = [r for r in records if r.fully_visible]
            speed = float(np.mean([r.speed_mps for r in full])) if full else None
            summaries.append({
                'id': vehicle.id, 'direction': vehicle.direction, 'lane': vehicle.lane,
                'kind': vehicle.kind, 'size_m': list(vehicle.size),
                'heading_deg': vehicle.heading_deg,
                'speed_mps': speed, 'speed_kmh': None if speed is None else speed * 3.6,
                'accel_mps2': vehicle.accel_mps2,
                'first_frame': records[0].frame, 'last_frame': records[-1].frame,
                'first_full_frame': full[0].frame if full else None,
                'last_full_frame': full[-1].frame if full else None,
                'n_full_frames': len(full),
            })
        return summaries

    def to_json(self) -> dict:
        """
        Return the whole truth as a JSON-ready dict.

        Returns
        -------
        dict
            ``scene, width, height, fps, frames, seed`` and ``vehicles``: the
            summaries, each with its ``frames`` list (one dict per frame).

        """
        scene = self._scene
        vehicles = []
        for summary in self.vehicle_summary():
            frames = [asdict(r) for r in self._frames[summary['id']]]
            for record in frames:
                del record['id']
            vehicles.append(dict(summary, frames=frames))
        frame_indices = [r.frame for rs in self._frames.values() for r in rs]
        return {'scene': scene.name, 'width': scene.width, 'height': scene.height,
                'fps': scene.fps, 'frames': scene.frames, 'seed': scene.seed,
                'frames_with_vehicles': len(set(frame_indices)), 'vehicles': vehicles}

    def write_json(self, path: str | Path) -> None:
        """
        Write the truth JSON (:meth:`to_json`).

        Parameters
        ----------
        path : str or pathlib.Path
            Output file.

        """
        Path(path).write_text(json.dumps(self.to_json(), indent=1), encoding='utf-8')

    def write_csv(self, path: str | Path) -> None:
        """
        Write one row per vehicle: id, speeds, heading, first and last frame.

        Parameters
        ----------
        path : str or pathlib.Path
            Output file.

        """
        columns = ['id', 'speed_mps', 'speed_kmh', 'heading_deg', 'first_frame', 'last_frame',
                   'direction', 'lane', 'n_full_frames']
        with open(path, 'w', newline='', encoding='utf-8') as stream:
            writer = csv.DictWriter(stream, fieldnames=columns, extrasaction='ignore')
            writer.writeheader()
            for summary in self.vehicle_summary():
                row = dict(summary)
                for key in ('speed_mps', 'speed_kmh'):
                    row[key] = '' if row[key] is None else f'{row[key]:.6f}'
                writer.writerow(row)
