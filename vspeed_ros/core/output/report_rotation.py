"""
A report file that rotates: the JSON rewritten per vehicle, closed every N vehicles, CSV appended.

A long run writes its per-vehicle report (:mod:`vspeed_ros.core.output.report`) as
a sequence of parts: ``report.json`` holds the vehicles of the current part
and is rewritten whenever vehicles finish; when it holds ``max_vehicles`` it
is saved as ``report-0001.json`` (then ``-0002``...) and a new, empty
``report.json`` starts, so memory and rewrite time stay bounded. The CSV
beside it (same name, ``.csv``) is written once with its header and then
only appended: every vehicle of the run in one file.

The object knows nothing of where the vehicles come from: the caller gives
a function that builds the complete report of a part from its vehicles
(source, frame rate, frames and stamps counted from the start).
"""

from pathlib import Path
from typing import Any, Callable

from vspeed_ros.core.output.output_files import check_writable
from vspeed_ros.core.output.report import vehicles_csv_text, write_report_json, write_vehicles_csv

#: Builds the report of a part from its vehicles (entries of ``vehicle_record``).
ReportBuilder = Callable[[list[dict[str, Any]]], dict[str, Any]]


class RotatingReport:
    """
    The report files of one run, rotated every ``max_vehicles`` vehicles.

    Parameters
    ----------
    path : str or pathlib.Path or None
        The JSON report (``report.json``); None: no file, the vehicles are
        still counted and the current part still bounded.
    max_vehicles : int
        Vehicles per part (at least 1).
    build : callable
        ``build(vehicles)`` returns the report of a part holding those
        vehicles (see :func:`vspeed_ros.core.output.report.build_report`).
    csv : bool
        Also write the per-vehicle CSV beside the JSON.
    overwrite : bool
        Replace report files that exist and were not written by this
        object (the JSON, the CSV, numbered parts of an earlier run); False:
        refuse them at construction.
    what : str
        Names the setting of ``path`` in error messages
        (``'parameter report.path'``).
    overwrite_hint : str
        How to allow replacing, in the refusal message
        (``'report.overwrite:=true'``).
    on_error : callable, optional
        ``on_error(message)`` when a file cannot be written (the run goes
        on); None: the ``OSError`` is raised.

    Raises
    ------
    ValueError
        When ``path`` cannot be written, or a report file exists and
        ``overwrite`` is False.

    """

    def __init__(self, path: str | Path | None, max_vehicles: int, build: ReportBuilder, *,
                 csv: bool = True, overwrite: bool = False, what: str = 'report path',
                 overwrite_hint: str = 'overwrite',
                 on_error: Callable[[str], None] | None = None) -> None:
        if max_vehicles < 1:
            raise ValueError(f'{what}: max_vehicles must be at least 1, not {max_vehicles}')
        self.path = None if path is None else Path(path)
        self.max_vehicles = int(max_vehicles)
        self.csv = bool(csv)
        self._build = build
        self._on_error = on_error
        #: Vehicles of the current part (at most ``max_vehicles``).
        self.vehicles: list[dict[str, Any]] = []
        #: Vehicles added since the start.
        self.total = 0
        #: Parts closed (numbered files written or, without a path, dropped).
        self.parts_written = 0
        self._csv_rows = 0  # rows of the current part already in the CSV
        self._csv_started = False
        if self.path is not None:
            # A report that could not be written is refused now, not at the first vehicle.
            check_writable(self.path, what=what)
        if self.path is not None and not overwrite:
            # Never replace a file this object did not create, unless told to.
            # Rotated parts of an earlier run (report-0001.json, ...) count too.
            path = self.path
            parts = sorted(path.parent.glob(
                f'{path.stem}-[0-9][0-9][0-9][0-9]{path.suffix}'))
            csv_files = [path.with_suffix('.csv')] if self.csv else []
            for existing in [path, *csv_files, *parts]:
                if existing.exists():
                    raise ValueError(f'{what}: {existing} exists (set '
                                     f'{overwrite_hint} to replace it)')

    def part_path(self, number: int) -> Path:
        """
        Return the path of a rotated part.

        Parameters
        ----------
        number : int
            Part number, from 1.

        Returns
        -------
        pathlib.Path
            ``report-0001.json`` beside ``report.json``.

        Raises
        ------
        ValueError
            Without a path.

        """
        if self.path is None:
            raise ValueError('a report without a path has no part files')
        return self.path.with_name(f'{self.path.stem}-{number:04d}{self.path.suffix}')

    def report(self) -> dict[str, Any]:
        """
        Return the report of the current part.

        Returns
        -------
        dict
            ``build(vehicles)`` of the current part.

        """
        return self._build(self.vehicles)

    def add(self, entry: dict[str, Any]) -> None:
        """
        Add a finished vehicle; close the part when it is full.

        The files are not rewritten here (but for a rotation): call
        :meth:`write` once after a batch of vehicles.

        Parameters
        ----------
        entry : dict
            The vehicle's report entry.

        """
        self.vehicles.append(entry)
        self.total += 1
        if len(self.vehicles) >= self.max_vehicles:
            self.rotate()

    def rotate(self) -> None:
        """
        Close the current part: write it as the next numbered file, start a new one.

        The part is a complete report of its vehicles; its CSV rows are
        appended first. The new, empty ``report.json`` is written at once.
        """
        self.parts_written += 1
        if self.path is not None:
            report = self.report()
            try:
                self.write()
                write_report_json(self.part_path(self.parts_written), report, overwrite=True)
            except OSError as err:
                self._error(self.part_path(self.parts_written), err)
        self.vehicles = []
        self._csv_rows = 0
        if self.path is not None:
            self.write()

    def write(self) -> None:
        """Rewrite the JSON of the current part and append its new rows to the CSV."""
        if self.path is None:
            return
        report = self.report()
        try:
            write_report_json(self.path, report, overwrite=True)
            if self.csv:
                self._append_csv(report)
        except OSError as err:
            self._error(self.path, err)

    def _error(self, path: Path, err: OSError) -> None:
        """Report a file that cannot be written (or raise without ``on_error``)."""
        if self._on_error is None:
            raise err
        self._on_error(f'report {path}: cannot write ({err})')

    def _append_csv(self, report: dict[str, Any]) -> None:
        """
        Write the CSV on first use, then append only the rows not yet in it.

        Parameters
        ----------
        report : dict
            The current part's report.

        """
        path = self.path.with_suffix('.csv')
        if not self._csv_started:
            write_vehicles_csv(path, report, overwrite=True)
            self._csv_started = True
            self._csv_rows = len(report['vehicles'])
            return
        new = report['vehicles'][self._csv_rows:]
        if not new:
            return
        # Rows only: the header line is in the file already.
        text = vehicles_csv_text({'vehicles': new}, header=False)
        with open(path, 'a', encoding='utf-8') as stream:
            stream.write(text)
        self._csv_rows += len(new)
