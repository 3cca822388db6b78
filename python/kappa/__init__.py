"""kappa from Python: orbit determination and inverse dynamics from curvature (Garber 2012).

The same library as the ``kappa`` command, called in process::

    import kappa
    [iss] = kappa.read("ISS.OEM_J2K_EPH.xml")          # list[Ephemeris], numpy t, r, v
    a = kappa.analyze(iss, model="auto", false_alarm=1e-3)
    a.table                                            # accel.csv as a DataFrame
    a.manoeuvres                                       # report.json's manoeuvres
    a.report["residual"]                               # the whole report.json

Settings are keyword arguments named as the command's flags, with ``_`` for ``-``
(``false_alarm=1e-3`` is ``--false-alarm 1e-3``); ``True`` gives a switch (``exact_field=True``),
``False`` or ``None`` leaves it out, a list repeats the flag's values. They are parsed and
checked by the command's own parsers, so a value outside its domain raises
:class:`UsageError` with the command's message. Units are kappa's: km, s, kg; accelerations
km/s^2, delta-V km/s (m/s where a column's name says so).

The work runs with the GIL released; results are the command's bit for bit (the tables are
the CSV text the command writes, read back exactly).
"""

from __future__ import annotations

import json
import os
from typing import Any, Iterable, Sequence, Union

import numpy as np

from . import _kappa
from ._kappa import Error, InputError, UsageError

__all__ = [
    "Analysis",
    "Ephemeris",
    "Error",
    "InputError",
    "Screening",
    "Simulation",
    "Table",
    "UsageError",
    "analyze",
    "curvature",
    "fit",
    "read",
    "screen",
    "simulate",
    "summary_csv",
    "write_summaries",
    "batch_folders",
    "read_with_messages",
    "check_analyze",
    "SUMMARY_COLUMNS",
]

__version__: str = _kappa.__version__

#: The columns of the CLI batch's ``summary.csv``, in order.
SUMMARY_COLUMNS: list[str] = list(_kappa.SUMMARY_COLUMNS)

PathLike = Union[str, "os.PathLike[str]"]

try:  # pandas is optional: tables are DataFrames with it, dicts of numpy arrays without.
    import pandas as _pd
except ImportError:  # pragma: no cover - exercised only without pandas
    _pd = None


def _flag_value(name: str, value: Any) -> list[str]:
    flag = "--" + name.replace("_", "-")
    if value is None or value is False or value is np.False_:
        return []
    if value is True or value is np.True_:
        return [flag]
    # `--flag=value`: a value that starts with `-` stays a value; a list repeats the flag.
    if isinstance(value, (list, tuple)):
        return [f"{flag}={_text(name, v)}" for v in value]
    return [f"{flag}={_text(name, value)}"]


def _text(name: str, value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        raise UsageError(f"{name}: a list of switches is not a setting")
    if isinstance(value, (float, np.floating)):
        # repr of the Python float is the shortest text that reads back to the same number:
        # the CLI's parser gets the very value given (np.float64's own repr would not parse).
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise UsageError(
        f"{name}: {type(value).__name__} is not a setting's value (give a str, a number, a path, True, or a list of them)"
    )


def _argv(settings: dict[str, Any], reserved: Iterable[str] = ()) -> list[str]:
    argv: list[str] = []
    for name in reserved:
        if name in settings:
            raise UsageError(f"{name}: set by the function's own argument, not as a setting")
    for name, value in settings.items():
        argv.extend(_flag_value(name, value))
    return argv


def _table(columns: list[tuple[str, str, Any]]):
    data: dict[str, np.ndarray] = {}
    for name, kind, payload in columns:
        if kind == "f8":
            data[name] = np.frombuffer(payload, dtype="<f8")
        elif kind == "i8":
            data[name] = np.frombuffer(payload, dtype="<i8")
        else:
            data[name] = np.array(payload, dtype=object)
    if _pd is not None:
        return _pd.DataFrame(data, copy=False)
    return data


#: A table: a pandas DataFrame when pandas is installed, else a dict of numpy arrays.
Table = Any


class Ephemeris:
    """One object of an ephemeris file, in memory (every segment of it, in file order).

    Attributes: ``object``, ``frame``, ``center`` (also ``centre``), ``time_scale``,
    ``epoch`` (the epoch of t = 0, ISO 8601 with its scale), ``path``, ``sha256`` (of the
    file's bytes), ``format``, ``segments``; ``t`` (s from ``epoch``, shape (N,)), ``r``
    (km, (N, 3)), ``v`` (km/s, (N, 3), or None when the file has no velocities) as read-only
    numpy arrays.
    """

    __slots__ = ("_native", "_arrays")

    def __init__(self, native: Any):
        self._native = native
        self._arrays = None

    def _load(self):
        if self._arrays is None:
            t, r, v = self._native._arrays()
            self._arrays = (
                np.frombuffer(t, dtype="<f8"),
                np.frombuffer(r, dtype="<f8").reshape(-1, 3),
                None if v is None else np.frombuffer(v, dtype="<f8").reshape(-1, 3),
            )
        return self._arrays

    @property
    def t(self) -> np.ndarray:
        return self._load()[0]

    @property
    def r(self) -> np.ndarray:
        return self._load()[1]

    @property
    def v(self) -> np.ndarray | None:
        return self._load()[2]

    object = property(lambda self: self._native.object)
    frame = property(lambda self: self._native.frame)
    center = property(lambda self: self._native.center)
    centre = center
    time_scale = property(lambda self: self._native.time_scale)
    epoch = property(lambda self: self._native.epoch)
    path = property(lambda self: self._native.path)
    sha256 = property(lambda self: self._native.sha256)
    format = property(lambda self: self._native.format)
    segments = property(lambda self: self._native.segments)

    def __len__(self) -> int:
        return len(self._native)

    def __repr__(self) -> str:
        return repr(self._native)


def read(path: PathLike, **settings: Any) -> list[Ephemeris]:
    """Reads an ephemeris file (CSV, CCSDS OEM KVN or XML, SP3): one :class:`Ephemeris` per
    object, in order of first appearance.

    Settings: those of ``kappa inspect``'s reading (``format``, ``epoch``, ``delimiter``,
    ``frame``, ``center``, ``sort``, ``dedupe``, ``velocity_units``, ``eop``), ``object``
    (only this one) and ``inertial=True`` (Earth-fixed states rotated to the GCRF, with
    ``eop`` when given). The reader's warnings and notes: :func:`read_with_messages`.
    """
    objects, _ = read_with_messages(path, **settings)
    return objects


def read_with_messages(path: PathLike, **settings: Any) -> tuple[list[Ephemeris], dict]:
    """:func:`read`, and the reader's ``{"warnings": [...], "notes": [...]}``."""
    objects, messages = _kappa.read(_argv(settings) + ["--", os.fspath(path)])
    return [Ephemeris(o) for o in objects], messages


#: The settings that say how to read a file (refused beside an already read Ephemeris).
_READ_SETTINGS = {"format", "epoch", "delimiter", "frame", "center", "sort", "dedupe",
                  "velocity_units", "object"}


class Analysis:
    """What :func:`analyze` found.

    ``table``: the per-sample ``accel.csv`` table; ``manoeuvres``: a list of dicts with the
    keys of ``report.json``'s ``manoeuvres``; ``report``: the dict ``report.json`` holds;
    ``summary``: the console summary; ``rows``: the rows ``summary.csv`` of a CLI batch holds
    for this object (one per arc); ``warnings``, ``notes``: the file's and the analysis'.
    """

    def __init__(self, raw: dict):
        self.report: dict = json.loads(raw["report"])
        self.table: Table = _table(raw["table"])
        self.summary: str = raw["summary"]
        self.rows: list[dict] = json.loads(raw["rows"])
        self.file_messages: dict = raw["file_messages"]
        self.messages: dict = raw["messages"]

    @property
    def manoeuvres(self) -> list[dict]:
        return self.report["manoeuvres"]

    @property
    def warnings(self) -> list[str]:
        return self.file_messages["warnings"] + self.messages["warnings"]

    @property
    def notes(self) -> list[str]:
        return self.file_messages["notes"] + self.messages["notes"]

    def __repr__(self) -> str:
        obj = self.rows[0]["object"] if self.rows else "?"
        return f"<kappa.Analysis of {obj}: {len(self.rows)} arcs, {len(self.manoeuvres)} manoeuvres>"


def analyze(
    path_or_ephemeris: Union[PathLike, Ephemeris],
    *,
    out: PathLike | None = None,
    **settings: Any,
) -> Analysis:
    """The hidden acceleration of one object, its manoeuvres and attribution (``kappa
    analyze``).

    ``path_or_ephemeris``: a file (of one object, or pick one with ``object=ID``) or an
    :class:`Ephemeris` from :func:`read`. ``out``: a folder to write the CLI's six outputs
    into as well (none: nothing is written). Settings: the flags of ``kappa analyze``
    (``model="zonal:6"``, ``false_alarm=1e-3``, ``eop=path``, ``mode="generic"``,
    ``sigma_km=0.001``, ``candidates="srp,drag"``, ...).
    """
    argv = _argv(settings, reserved=("out", "files"))
    native = None
    if isinstance(path_or_ephemeris, Ephemeris):
        given = sorted(set(settings) & _READ_SETTINGS)
        if given:
            raise UsageError(
                f"{', '.join(given)}: how to read a file; this Ephemeris was read already (give them to kappa.read)"
            )
        native = path_or_ephemeris._native
        target = native.path
    else:
        target = os.fspath(path_or_ephemeris)
    write = out is not None
    argv += ["--out", os.fspath(out) if write else "<memory>", "--", target]
    return Analysis(_kappa.analyze(argv, native, write))


def fit(path: PathLike, *, out: PathLike | None = None, **settings: Any) -> tuple[Table, dict]:
    """The smoothing fit (``kappa fit``): r, v, a, jerk and their 1-sigma at every sample,
    as the ``fit.csv`` table, and the messages. ``out``: also write the CSV there."""
    raw = _kappa.fit(_argv(settings, reserved=("out",)) + ["--", os.fspath(path)],
                     None if out is None else os.fspath(out))
    return _table(raw["table"]), raw["messages"]


def curvature(path: PathLike, *, out: PathLike | None = None, **settings: Any) -> tuple[Table, dict]:
    """The curvature history (``kappa curvature``): the ``curvature.csv`` table and the
    messages. ``out``: also write the CSV there; ``plot=PATH.svg``: the plot."""
    raw = _kappa.curvature(_argv(settings, reserved=("out",)) + ["--", os.fspath(path)],
                           None if out is None else os.fspath(out))
    return _table(raw["table"]), raw["messages"]


class Simulation:
    """What :func:`simulate` made: ``ephemeris`` (an :class:`Ephemeris`), ``truth`` (the
    truth file's table: t and the hidden acceleration), ``burns`` (its ``# burn K:`` lines),
    ``summary``."""

    def __init__(self, raw: dict):
        objects = [Ephemeris(o) for o in raw["ephemerides"]]
        self.ephemeris: Ephemeris = objects[0]
        self.truth: Table = _table(raw["truth"])
        self.burns: list[str] = list(raw["burns"])
        self.summary: str = raw["summary"]


def simulate(
    scenario: PathLike,
    *,
    out: PathLike | None = None,
    truth: PathLike | None = None,
    **settings: Any,
) -> Simulation:
    """A scenario integrated to an ephemeris and the truth of its hidden forces (``kappa
    simulate``). Settings: ``noise_km``, ``noise_km_s``, ``seed``, ``velocities``,
    ``gravity``. ``out``, ``truth``: also write the files there."""
    raw = _kappa.simulate(
        _argv(settings, reserved=("out", "truth")) + ["--", os.fspath(scenario)],
        None if out is None else os.fspath(out),
        None if truth is None else os.fspath(truth),
    )
    return Simulation(raw)


class Screening:
    """What :func:`screen` found: ``table`` (one row per candidate, the CLI's ``--csv``),
    ``report`` (the dict of its ``--out``), ``exit_code`` (0 every candidate feasible, 1 some
    infeasible, 2 some could not be screened), ``summary``, ``messages``."""

    def __init__(self, raw: dict):
        self.table: Table = _table(raw["table"])
        self.report: dict = json.loads(raw["report"])
        self.exit_code: int = raw["exit_code"]
        self.summary: str = raw["summary"]
        self.messages: dict = raw["messages"]

    @property
    def feasible(self) -> bool:
        return self.exit_code == 0


def screen(
    candidates: Union[PathLike, Sequence[PathLike]],
    *,
    capability: PathLike,
    **settings: Any,
) -> Screening:
    """Thrust-feasibility screening (``kappa screen``) of candidate trajectories (ephemeris
    files, ``kappa control`` scenarios, or folders of them) against a propulsion capability.
    Settings: the flags of ``kappa screen`` (``model``, ``confidence``, ``method``,
    ``max_thrust_n``, ``out``, ``csv``, ...)."""
    if isinstance(candidates, (str, os.PathLike)):
        candidates = [candidates]
    argv = _argv(settings, reserved=("capability",))
    argv += ["--capability", os.fspath(capability), "--"] + [os.fspath(c) for c in candidates]
    return Screening(_kappa.screen(argv))


def check_analyze(**settings: Any) -> None:
    """Checks settings of :func:`analyze` without any work: the parsers, the model list, the
    gravity and EOP files. Raises as :func:`analyze` would."""
    _kappa.check_analyze(_argv(settings, reserved=("out", "files")) + ["--out", "<memory>", "--", "<none>"])


def batch_folders(files: Sequence[PathLike], objects: Sequence[tuple[int, str]]) -> list[str]:
    """The folder the CLI batch gives each ``(index into files, object)``, in the batch's
    order (file by file, objects in their order of first appearance)."""
    return _kappa.batch_folders([os.fspath(f) for f in files], [(int(k), str(o)) for k, o in objects])


def summary_csv(rows: Sequence[dict]) -> str:
    """``summary.csv``'s text for rows (:attr:`Analysis.rows`, concatenated in the batch's
    order), byte for byte as the CLI batch writes it."""
    # json.dumps writes each float's shortest round-trip text, which kappa reads back exactly.
    return _kappa.summary_csv(json.dumps(list(rows)))


def write_summaries(out: PathLike, rows: Sequence[dict], files: Sequence[tuple[str, list[str], list[str]]]) -> None:
    """Writes ``summary.csv`` and ``summary.json`` into the folder ``out`` as the CLI batch
    does (both or neither); ``files`` is ``[(file, warnings, notes)]``, each file once."""
    _kappa.write_summaries(os.fspath(out), json.dumps(list(rows)), [(f, list(w), list(n)) for f, w, n in files])
