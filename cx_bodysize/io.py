"""Result and model files: atomic writes, a schema tag, and validated loading.

Every file is written to a temporary name in the destination folder and renamed into
place (``os.replace`` is atomic on POSIX), so an interrupted run never leaves a
half-written ``summary.json``: it leaves no file, or the previous one. Only a regular file
is ever replaced (a folder, FIFO, socket or device is refused; a symlink is written
through), and the floats of result files are written to ``FLOAT_DIGITS`` significant
digits.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io as _io
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "atomic_write_bytes",
    "atomic_write_text",
    "writable_target",
    "FLOAT_DIGITS",
    "EXACT_KINDS",
    "write_json",
    "read_json",
    "write_csv",
    "OLD_COLUMN_NAMES",
    "read_table",
    "read_toml",
    "write_toml",
    "ensure_out_dir",
    "check_writable_file",
    "to_jsonable",
    "RowLog",
    "NWBContent",
    "decision_units",
    "write_nwb",
    "inspect_nwb",
    "NWB_INSPECTOR_IGNORE",
    "NWB_BOOLEAN_TRIAL_COLUMNS",
    "to_neo",
]

#: Version of every JSON file this package writes; bumped when a field changes meaning.
SCHEMA_VERSION = 1


def ensure_out_dir(path: str | os.PathLike) -> Path:
    """Create an output folder (with parents) and check that it is writable.

    Raises
    ------
    ValueError
        If the path exists and is not a folder, or cannot be created or written.
    """
    if str(path) == "":
        raise ValueError("out must name a folder, got an empty path ('')")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"out must be a folder, but {str(p)!r} is a file")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create output folder {str(p)!r}: {exc.strerror}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {str(p)!r} is not writable")
    return p


def check_writable_file(path: str | os.PathLike, *, what: str = "file") -> Path:
    """Check, before any work, that a file can be written at ``path`` (its folder is created).

    Raises
    ------
    ValueError
        Naming the path and why it cannot be written.
    """
    p = Path(path)
    if str(path) == "" or p.name == "":
        raise ValueError(f"{what} must name a file, got {str(path)!r}")
    if p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a folder, not a file")
    target = writable_target(p, what=what)
    try:
        folder = ensure_out_dir(target.parent if str(target.parent) else ".")
    except ValueError as exc:
        raise ValueError(f"cannot write {what} {str(p)!r}: {exc}") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".check", dir=folder)
    except OSError as exc:
        raise ValueError(f"cannot write {what} {str(p)!r}: {exc.strerror}") from None
    os.close(fd)
    os.unlink(tmp)
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _kind_of(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def writable_target(path: str | os.PathLike, *, what: str = "file") -> Path:
    """The file an atomic write of ``path`` replaces: ``path`` itself, or what its symlinks
    lead to.

    A write never replaces what is not a regular file: a folder, a FIFO, a socket or a
    device at ``path`` (or at the end of its symlinks) is refused. A symlink is written
    through: its target gets the new content, and the link stays (a dangling link creates
    its target), as ``open(path, "w")`` would do.

    Raises
    ------
    ValueError
        Naming ``path`` and what is there, for anything but a regular file or nothing.
    """
    p = Path(path)
    if str(path) == "" or p.name == "":
        raise ValueError(f"{what} must name a file, got {str(path)!r}")
    target = Path(os.path.realpath(p)) if p.is_symlink() else p
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise ValueError(f"cannot write {what} {str(p)!r}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        via = f" (through its symlink to {str(target)!r})" if target != p else ""
        raise ValueError(
            f"cannot write {what} {str(p)!r}: it is {_kind_of(mode)}{via}, and a write "
            "replaces only a regular file"
        )
    return target


@contextlib.contextmanager
def _replacing(p: Path, target: Path, suffix: str, what: str = "file"):
    """The path of an empty temporary file beside ``target`` (the file ``p`` names or leads
    to), which replaces ``target`` in one rename when the block has written it: with the
    user's usual mode, once :func:`writable_target` has checked ``p`` again (nothing took
    its place meanwhile). On any error the temporary file is removed, and an OSError names
    ``p``, never the temporary file."""
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
        os.close(fd)
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        writable_target(p, what=what)
        os.replace(tmp, target)
    except OSError as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise _on_user_path(exc, p) from None
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    The file gets the user's usual mode (0644 under a 022 umask), not the 0600 of a
    temporary file. Only a regular file is replaced: a folder, FIFO, socket or device at
    ``path`` is refused, and a symlink is written through to its target (see
    :func:`writable_target`). Returns ``path``.

    Raises
    ------
    ValueError
        If ``path`` is not a regular file (nor absent).
    OSError
        If the write fails (no such folder, no permission, a full disk), naming ``path``,
        never the temporary file.
    """
    p = Path(path)
    with _replacing(p, writable_target(p), ".tmp") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return p


def _on_user_path(exc: OSError, path: Path) -> OSError:
    """The same error (errno, subclass) naming the user's path instead of a temporary one."""
    if exc.errno is None:
        return OSError(f"cannot write {str(path)!r}: {exc}")
    return OSError(exc.errno, exc.strerror, str(path))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 text atomically (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


#: Significant digits of every float in the result files (``summary.json`` and the CSV
#: tables): more than any figure of a run resolves, fewer than float arithmetic's noise, so
#: that 0.1 + 0.2 is written 0.3, not 0.30000000000000004. Read back, a value is within
#: half a unit of its 12th digit of the one computed (a relative 5e-12 at most).
FLOAT_DIGITS = 12

#: The JSON kinds written with every digit: a model's state, which a later run continues
#: from bit for bit (``BodySizeModel.save``, ``MultiOutputModel.save``).
EXACT_KINDS = frozenset({"body_size_model", "multi_output_model"})


def _round(x: float, digits: int) -> float:
    if x == 0 or not math.isfinite(x):
        return x
    return float(f"{x:.{digits}g}")


def to_jsonable(obj: Any, *, digits: int | None = FLOAT_DIGITS) -> Any:
    """Convert numpy scalars and arrays (and NaN, as null) into plain JSON values.

    Floats are rounded to ``digits`` significant digits (``FLOAT_DIGITS``, the result
    files' precision; None keeps every digit).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, digits=digits) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), digits=digits)
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, digits=digits) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        if not math.isfinite(x):
            return None
        return x if digits is None else _round(x, digits)
    return obj


def write_json(
    path: str | os.PathLike, data: Mapping[str, Any], *, kind: str, exact: bool | None = None
) -> Path:
    """Write a JSON object tagged with ``schema`` and ``kind``, atomically.

    Parameters
    ----------
    path : path-like
        Destination.
    data : mapping
        The content; numpy values and NaN are converted (NaN becomes null).
    kind : str
        What the file is, e.g. ``"parallax"`` or ``"body_size_model"``.
    exact : bool, optional
        Keep every digit of the floats (default: for the kinds of ``EXACT_KINDS``, the model
        files); otherwise they are rounded to ``FLOAT_DIGITS`` significant digits.
    """
    keep = kind in EXACT_KINDS if exact is None else exact
    body = to_jsonable(dict(data), digits=None if keep else FLOAT_DIGITS)
    payload = {"schema": SCHEMA_VERSION, "kind": kind, **body}
    return atomic_write_text(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")


def _read_text(p: Path) -> str:
    """A file's UTF-8 text; ValueError naming the file if it cannot be read or decoded."""
    try:
        return p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not UTF-8 text (byte {exc.start}: {exc.reason})") from None


def read_json(path: str | os.PathLike, *, kind: str | tuple[str, ...]) -> dict[str, Any]:
    """Read a file written by :func:`write_json`, checking its schema and kind (one kind,
    or a tuple of the kinds accepted; ``data["kind"]`` says which it is).

    Raises
    ------
    ValueError
        For a missing, corrupt (not UTF-8, not JSON) or foreign file, naming the path and
        what is wrong.
    """
    p = Path(path)
    text = _read_text(p)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict) or "schema" not in data or "kind" not in data:
        raise ValueError(f"{str(p)!r} is not a cx_bodysize file (no schema/kind fields)")
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    if data["kind"] not in kinds:
        wanted = " or ".join(repr(k) for k in kinds)
        raise ValueError(f"{str(p)!r} holds a {data['kind']!r}, not a {wanted}")
    if data["schema"] != SCHEMA_VERSION:
        raise ValueError(
            f"{str(p)!r} has schema {data['schema']!r}; this version reads schema {SCHEMA_VERSION}"
        )
    return data


def write_csv(
    path: str | os.PathLike, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]
) -> Path:
    """Write a tidy CSV (one row per observation) atomically; floats to ``FLOAT_DIGITS``
    significant digits, NaN as an empty cell."""
    buf = _io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="raise")
    writer.writeheader()
    for row in rows:
        writer.writerow(_csv_row(row, columns))
    return atomic_write_text(path, buf.getvalue())


def _csv_row(row: Mapping[str, Any], columns: Sequence[str]) -> dict[str, Any]:
    return {c: to_jsonable(row.get(c)) for c in columns}


#: The old names of per-trial table columns and their names since cx_bodysize 0.2.0: the
#: fly's ``attempts.csv`` and ``development.csv`` and the PB accuracy's ``trials.csv`` took
#: the robot tables' vocabulary (``k``, the PB's decoded D/E; ``v_th``, mV; ``attempted``;
#: ``explore``). :func:`read_table` still reads a table of the old names, for one release.
OLD_COLUMN_NAMES = {
    "k_est": "k",
    "v_th_mV": "v_th",
    "attempt": "attempted",
    "explored": "explore",
}


def read_table(source):
    """A per-trial table (a CSV file or a ``pandas.DataFrame``) in the current column names.

    The tables of ``cx-bodysize reproduce`` written before cx_bodysize 0.2.0 name some
    columns otherwise (:data:`OLD_COLUMN_NAMES`: ``k_est``, ``v_th_mV``, ``attempt``,
    ``explored``); each is renamed to its new name (``k``, ``v_th``, ``attempted``,
    ``explore``) with a ``FutureWarning`` naming the old and the new name. A column whose
    new name is already there is left as it is. The old names are read until the next
    release.

    Parameters
    ----------
    source : path-like or pandas.DataFrame
        A CSV file (read with ``pandas.read_csv``) or a table already read (never changed
        in place: a renamed copy is returned, or the table itself if nothing is renamed).

    Returns
    -------
    pandas.DataFrame
        The table, its old column names renamed.
    """
    import warnings

    import pandas as pd

    table = source if isinstance(source, pd.DataFrame) else pd.read_csv(source)
    renames = {
        old: new
        for old, new in OLD_COLUMN_NAMES.items()
        if old in table.columns and new not in table.columns
    }
    for old, new in renames.items():
        warnings.warn(
            f"the column {old!r} is named {new!r} since cx_bodysize 0.2.0; the old name is "
            "read until the next release",
            FutureWarning,
            stacklevel=2,
        )
    return table.rename(columns=renames) if renames else table


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """Read a TOML file.

    Raises
    ------
    ValueError
        For a missing or unreadable file, text that is not UTF-8, or invalid TOML (with the
        line), naming the path.
    """
    import tomllib

    p = Path(path)
    text = _read_text(p)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not valid TOML: {exc}") from None


def write_toml(path: str | os.PathLike, data: Mapping[str, Any], *, header: str = "") -> Path:
    """Write ``data`` (plain values, nested tables) as TOML, atomically, after ``header``
    (comment lines)."""
    import tomli_w

    def clean(v: Any) -> Any:
        if isinstance(v, Mapping):
            return {str(k): clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return v.item()
        return v

    body = tomli_w.dumps(clean(dict(data)))
    lead = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return atomic_write_text(path, lead + body)


class RowLog:
    """A tidy CSV appended and flushed row by row, so an interrupted run keeps its rows.

    Parameters
    ----------
    path : path-like or None
        The CSV to write (None: keep the rows in memory only).
    columns : sequence of str
        Its columns; a row's other keys are ignored. Floats are written to
        ``FLOAT_DIGITS`` significant digits, NaN as an empty cell.

    Attributes
    ----------
    rows : list of dict
        Every row appended, as given.
    """

    def __init__(self, path: str | os.PathLike | None, columns: Sequence[str]) -> None:
        self.columns = list(columns)
        self.rows: list[dict] = []
        self._fh = None
        if path is not None:
            # Not a FIFO or a device (open would block on one, or write into it).
            target = writable_target(path)
            self._fh = open(target, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._writer = csv.DictWriter(self._fh, fieldnames=self.columns)
            self._writer.writeheader()
            self._fh.flush()

    def append(self, row: Mapping[str, Any]) -> None:
        """Record one row and flush it to disk."""
        self.rows.append(dict(row))
        if self._fh is not None:
            self._writer.writerow(_csv_row(row, self.columns))
            self._fh.flush()

    def extend(self, rows) -> None:
        """Record many rows, then flush them to disk once."""
        for row in rows:
            self.rows.append(dict(row))
            if self._fh is not None:
                self._writer.writerow(_csv_row(row, self.columns))
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        """Flush to disk and close the file."""
        if self._fh is not None and not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()


# -- NWB and Neo -----------------------------------------------------------------------------------
def _need(module: str, extra: str):
    """Import an optional dependency, or say which extra installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{module} is needed for this; install the extra: pip install 'cx_bodysize[{extra}]'"
        ) from None


@dataclasses.dataclass
class NWBContent:
    """What an experiment puts into an NWB file (see :func:`write_nwb`).

    Attributes
    ----------
    trials : list of dict
        One row per trial, each with ``start_time`` and ``stop_time`` (s, session time) and
        the columns of ``trial_columns``.
    trial_columns : dict of str -> str
        Column name -> description (the unit in it).
    units : list of dict
        One per recorded neuron: ``spike_times`` (s, session time), ``layer`` (str) and
        ``index`` (int, 0-based within its layer).
    series : dict of str -> dict
        Time series for the processing module "learning": name -> ``data``, ``timestamps``
        (s), ``unit`` and ``description``. Regular timestamps are written as a
        ``starting_time`` and a ``rate``.
    subject : dict
        The simulated subject: ``subject_id``, ``description``, ``sex`` and, for an
        animal, ``species`` (Latin binomial).
    notes : str
        Added to the file's ``notes``: what its timeline means, for instance.
    spike_resolution_s : float, s, optional
        The smallest difference between two spike times (the network's time step).
    """

    trials: list = dataclasses.field(default_factory=list)
    trial_columns: dict = dataclasses.field(default_factory=dict)
    units: list = dataclasses.field(default_factory=list)
    series: dict = dataclasses.field(default_factory=dict)
    subject: dict = dataclasses.field(
        default_factory=lambda: {
            "subject_id": "cx_bodysize-model",
            "sex": "O",
            "description": "a simulated central-complex model",
        }
    )
    notes: str = ""
    spike_resolution_s: float | None = None


def decision_units(decisions, n: int, outputs: Sequence[str]) -> list[dict]:
    """The spikes of every decision as NWB units: PB layers 1 and 2 and the output neurons.

    Parameters
    ----------
    decisions : iterable of (float, decision)
        Each decision with its session time (s): a ``Decision`` of
        :class:`~cx_bodysize.model.BodySizeModel` (its output spikes an array, named by
        ``outputs[0]``) or a ``MultiDecision`` (a dict by neuron name).
    n : int
        Neurons per PB layer.
    outputs : sequence of str
        The output neurons' names, the units' ``layer``.

    Returns
    -------
    list of dict
        One unit per neuron (``layer``, ``index``, ``spike_times`` in session s: the
        decision's time plus the network's time within its window).
    """
    spikes: dict = {}
    outputs = list(outputs)
    for t_s, d in decisions:
        out = d.output_spikes
        by_name = out if isinstance(out, dict) else {outputs[0]: out}
        layers = [
            ("pb_layer1", d.estimate.layer1_spikes),
            ("pb_layer2", d.estimate.layer2_spikes),
        ]
        for name in outputs:
            times = np.asarray(by_name.get(name, ()), dtype=float)
            layers.append((name, (np.zeros(times.size, dtype=int), times)))
        for layer, (i, t) in layers:
            for k, tk in zip(np.asarray(i, dtype=int), np.asarray(t, dtype=float), strict=True):
                spikes.setdefault((layer, int(k)), []).append(t_s + tk / 1e3)
    sizes = [("pb_layer1", n), ("pb_layer2", n), *((name, 1) for name in outputs)]
    return [
        {"layer": layer, "index": k, "spike_times": sorted(spikes.get((layer, k), []))}
        for layer, size in sizes
        for k in range(size)
    ]


def write_nwb(
    path: str | os.PathLike,
    content: NWBContent,
    *,
    experiment: str,
    seed: int,
    config_text: str,
    description: str,
) -> Path:
    """Write one run as an NWB file (pynwb), atomically.

    The trials table (``TimeIntervals``), the recorded neurons' spikes as units (with their
    layer and index as columns), the time series in a processing module "learning", and the
    config (TOML text) in the file's ``experiment_description``; the package version, the
    experiment and the seed in its metadata.

    Raises
    ------
    ImportError
        Without pynwb (the ``nwb`` extra).
    ValueError
        If the destination folder is not writable.
    """
    import datetime
    import uuid

    pynwb = _need("pynwb", "nwb")
    from cx_bodysize import __version__

    p = Path(path)
    check_writable_file(p, what="the NWB file")
    nwbfile = pynwb.NWBFile(
        session_description=description,
        identifier=str(uuid.uuid4()),
        session_start_time=datetime.datetime.now(datetime.timezone.utc),
        experiment_description=config_text,
        session_id=f"{experiment}-seed{seed}",
        source_script=f"cx_bodysize {__version__} (cx-bodysize {experiment} --seed {seed})",
        source_script_file_name="cx_bodysize",
        notes=f"Simulated with cx_bodysize {__version__}: experiment {experiment!r}, "
        f"seed {seed}." + (f" {content.notes}" if content.notes else ""),
        keywords=["cx_bodysize", "simulation", "body size", "central complex"],
        institution="simulation",
        lab="cx_bodysize",
    )
    nwbfile.subject = pynwb.file.Subject(**content.subject)
    if content.trials:
        for name, text in content.trial_columns.items():
            if name in NWB_BOOLEAN_TRIAL_COLUMNS:
                text = (
                    f"{text}; written as a boolean: True for 1, False for 0 and where there "
                    "was no attempt (the attempted column says which)"
                )
            nwbfile.add_trial_column(name=name, description=text)
        for row in content.trials:
            nwbfile.add_trial(**{k: _nwb_value(v, k) for k, v in row.items()})
    if content.units:
        if content.spike_resolution_s is not None:
            nwbfile.units = pynwb.misc.Units(
                name="units",
                description="the recorded neurons of the model",
                resolution=float(content.spike_resolution_s),
            )
        nwbfile.add_unit_column(
            name="layer", description="the population of the neuron (PB layer 1, 2, output)"
        )
        nwbfile.add_unit_column(
            name="index", description="the neuron's 0-based index in its population"
        )
        for u in content.units:
            nwbfile.add_unit(
                spike_times=np.asarray(u["spike_times"], dtype=float),
                layer=str(u["layer"]),
                index=int(u["index"]),
            )
    if content.series:
        module = nwbfile.create_processing_module(
            name="learning", description="what the model learned, over time"
        )
        for name, s in content.series.items():
            module.add(
                pynwb.TimeSeries(
                    name=name,
                    data=np.asarray(s["data"], dtype=float),
                    unit=s["unit"],
                    description=s["description"],
                    **_nwb_times(s["timestamps"]),
                )
            )
    with _replacing(p, writable_target(p, what="the NWB file"), ".tmp.nwb", "the NWB file") as tmp:
        with pynwb.NWBHDF5IO(tmp, "w") as io_:
            io_.write(nwbfile)
    return p


#: Trial columns written as booleans. An experiment gives them as bools or 0/1, and as None
#: or NaN for a trial without an attempt, which is written False: the table's
#: ``attempted`` says whether there was one, so nothing is lost.
NWB_BOOLEAN_TRIAL_COLUMNS = ("success",)

#: nwbinspector checks that a simulation cannot honestly satisfy, skipped by
#: :func:`inspect_nwb`: every subject's age or date of birth (CRITICAL; a model has
#: neither) and a species (BEST_PRACTICE_VIOLATION; the robot and the PB network alone are
#: no animal, and NCBI's taxonomy has no entry for them). The flies' files name their
#: species. We invent neither; see docs/ecosystem.md.
NWB_INSPECTOR_IGNORE = ("check_subject_age", "check_subject_species_exists")


def inspect_nwb(path: str | os.PathLike, *, ignore: Sequence[str] = NWB_INSPECTOR_IGNORE):
    """Run nwbinspector on a file and return its messages (a list).

    The checks in ``NWB_INSPECTOR_IGNORE`` are skipped: a simulated subject has no age, and
    the robot no species. Files written by ``write_nwb`` then give no CRITICAL, ERROR or
    BEST_PRACTICE_VIOLATION message (``tests/test_ecosystem.py`` checks every experiment's).

    Raises
    ------
    ImportError
        Without nwbinspector (the ``nwb`` extra).
    """
    nwbinspector = _need("nwbinspector", "nwb")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"inspect_nwb: no NWB file at path={str(p)!r}")
    return list(nwbinspector.inspect_nwbfile(nwbfile_path=str(p), ignore=list(ignore)))


def _nwb_times(timestamps) -> dict[str, Any]:
    """A series' times: a start and a rate when they are regular (as NWB's best practice
    asks, to 1 ns as nwbinspector compares them), else the timestamps."""
    t = np.asarray(timestamps, dtype=float)
    if t.size > 2:
        step = np.diff(t)
        if step[0] > 0 and np.unique(step.round(9)).size == 1:
            return {"starting_time": float(t[0]), "rate": 1.0 / float(step.mean())}
    return {"timestamps": t}


def _nwb_value(v: Any, column: str = "") -> Any:
    if column in NWB_BOOLEAN_TRIAL_COLUMNS:
        if v is None or (isinstance(v, float | np.floating) and math.isnan(v)):
            return False
        if isinstance(v, bool | np.bool_) or v in (0, 1):
            return bool(v)
        raise ValueError(f"trial column {column!r} holds booleans (or None, NaN), got {v!r}")
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _population_spikes(population: str, value: Any) -> tuple[np.ndarray, np.ndarray]:
    """(indices, times) of one population given as (indices, times) or as times alone."""
    if isinstance(value, tuple | list) and len(value) == 2 and all(np.ndim(x) == 1 for x in value):
        i, t = (np.asarray(x) for x in value)
        if i.size != t.size:
            raise ValueError(
                f"{population}: {i.size} indices for {t.size} times; give (indices, times) "
                "of one length, or the times of one neuron alone"
            )
        return i.astype(int), t.astype(float)
    t = np.asarray(value, dtype=float)
    if t.ndim != 1:
        raise ValueError(
            f"{population}: give (indices, times in ms) or the times (ms) of one neuron, "
            f"got an array of shape {t.shape}"
        )
    return np.zeros(t.size, dtype=int), t


def to_neo(
    spikes: Mapping[str, tuple | np.ndarray],
    *,
    t_stop_ms: float,
    sizes: Mapping[str, int] | None = None,
    name: str = "cx_bodysize",
):
    """Spikes of a decision (or any run) as a ``neo.Block`` of ``SpikeTrain`` objects, in ms.

    Parameters
    ----------
    spikes : mapping of str -> (indices, times in ms), or times in ms
        Per population (e.g. ``"pb_layer1"``, ``"pb_layer2"``, ``"decision"``): a tuple
        ``(indices, times)``, as ``ParallaxEstimate.layer1_spikes`` and ``layer2_spikes``
        hold, or a 1-D array of times alone, a population of one neuron (index 0), as
        ``Decision.output_spikes`` and each entry of ``MultiDecision.output_spikes`` hold.
    t_stop_ms : float, ms
        The end of the recording (the decision window).
    sizes : mapping of str -> int, optional
        Neurons per population (default: one more than the largest index that fired); every
        neuron gets a train, silent ones an empty one.
    name : str
        The block's name.

    Returns
    -------
    neo.Block
        One segment; one ``SpikeTrain`` per neuron, annotated with ``population`` and
        ``index``, and one ``Group`` per population, so that Elephant works on them.

    Raises
    ------
    ValueError
        For no spikes at all, a spike after ``t_stop_ms``, or a population that is neither
        ``(indices, times)`` nor a 1-D array of times.
    ImportError
        Without neo (the ``nwb`` extra).
    """
    neo = _need("neo", "nwb")
    pq = _need("quantities", "nwb")
    parsed = {pop: _population_spikes(pop, v) for pop, v in spikes.items()}
    if not parsed or all(t.size == 0 for _, t in parsed.values()) and not sizes:
        raise ValueError(
            "to_neo needs spikes: the run has none (give sizes= to export silent neurons)"
        )
    block = neo.Block(name=name)
    segment = neo.Segment(name="decision")
    block.segments.append(segment)
    for population, (i, t) in parsed.items():
        if t.size and t.max() > t_stop_ms:
            raise ValueError(
                f"{population}: a spike at {t.max():g} ms lies after t_stop_ms={t_stop_ms:g} ms"
            )
        n = (sizes or {}).get(population, int(i.max()) + 1 if i.size else 0)
        group = neo.Group(name=population)
        for k in range(n):
            train = neo.SpikeTrain(
                np.sort(t[i == k]) * pq.ms,
                t_stop=t_stop_ms * pq.ms,
                name=f"{population}[{k}]",
                population=population,
                index=k,
            )
            segment.spiketrains.append(train)
            group.add(train)
        block.groups.append(group)
    return block
