"""
What the ``demo`` prints while it runs: progress, and one line per vehicle as it leaves.

The vehicle lines come from the report speed_node rewrites on each finished
vehicle (:class:`VehicleFeed`), with its directions in words.
"""

import json
import math
from pathlib import Path
import sys
from typing import Any, Mapping


def image_direction(vehicle: Mapping[str, Any]) -> str:
    """
    Describe where a vehicle went in the image, from its first to its last tracked point.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle (with ``trajectory``).

    Returns
    -------
    str
        ``'left to right'``, ``'right to left'``, ``'down the image'`` or
        ``'up the image'`` (the larger of the two image displacements), or
        ``'in place'`` for fewer than two points.

    """
    points = vehicle.get('trajectory') or []
    if len(points) < 2:
        return 'in place'
    du = points[-1]['u'] - points[0]['u']
    dv = points[-1]['v'] - points[0]['v']
    if abs(du) >= abs(dv):
        return 'left to right' if du > 0 else 'right to left'
    return 'down the image' if dv > 0 else 'up the image'


def road_direction(heading_deg: float | None) -> str:
    """
    Name the road axis nearest to a heading.

    Parameters
    ----------
    heading_deg : float or None
        Heading in degrees, counter-clockwise from +x.

    Returns
    -------
    str
        ``'+x'``, ``'+y'``, ``'-x'`` or ``'-y'``; ``'?'`` when unknown.

    """
    if heading_deg is None or not math.isfinite(heading_deg):
        return '?'
    # Quadrants of 90 degrees centred on the axes.
    return ('+x', '+y', '-x', '-y')[int(((heading_deg + 45.0) % 360.0) // 90.0)]


def vehicle_line(vehicle: Mapping[str, Any], units: str, when: str = 'left') -> str:
    """
    Return the one line printed for a finished vehicle.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle.
    units : str
        ``'m'`` (road speeds) or ``'px'`` (image-space speeds).
    when : str
        ``'left'`` (track ended) or ``'still tracked at the end'``.

    Returns
    -------
    str
        Id, direction and speed (km/h and m/s, or px/s), or that no speed
        was measured.

    """
    direction = image_direction(vehicle)
    if units == 'm' and vehicle.get('heading_deg') is not None:
        direction += (f', heading {round(vehicle["heading_deg"]) % 360} deg '
                      f'({road_direction(vehicle["heading_deg"])})')
    speed = vehicle.get('speed_mps')
    if speed is None:
        text = 'too short a track for a speed'
    elif units == 'm':
        text = f'{speed * 3.6:6.1f} km/h ({speed:.2f} m/s)'
    else:
        text = f'{speed:6.1f} px/s (image space)'
    return f'vehicle {vehicle["id"]:>3} {when}: {text}, {direction}'


def read_report(path: Path) -> dict[str, Any] | None:
    """
    Read speed_node's report if it exists (it is written atomically).

    Parameters
    ----------
    path : pathlib.Path
        Report JSON.

    Returns
    -------
    dict or None
        The report, or None when it is missing or not (yet) valid.

    """
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


class VehicleFeed:
    """
    Print each vehicle once, as it appears in the rewritten report.

    Parameters
    ----------
    report_path : pathlib.Path
        speed_node's report JSON.

    """

    def __init__(self, report_path: Path) -> None:
        self.report_path = report_path
        self.printed: set[int] = set()
        self._mtime = 0.0

    def poll(self, when: str = 'left') -> dict[str, Any] | None:
        """
        Print the vehicles new in the report since the last call.

        Parameters
        ----------
        when : str
            Passed to :func:`vehicle_line`.

        Returns
        -------
        dict or None
            The report read, or None when it did not change.

        """
        try:
            mtime = self.report_path.stat().st_mtime
        except OSError:
            return None
        if mtime == self._mtime:
            return None
        report = read_report(self.report_path)
        if report is None:
            return None
        self._mtime = mtime
        for vehicle in report.get('vehicles', []):
            if vehicle['id'] not in self.printed:
                self.printed.add(vehicle['id'])
                print(vehicle_line(vehicle, report.get('units', 'm'), when), flush=True)
        return report


def progress(text: str) -> None:
    """
    Print one progress line on stderr.

    Parameters
    ----------
    text : str
        The message.

    """
    print(f'demo: {text}', file=sys.stderr, flush=True)
