"""Result and model files: atomic writes, a schema tag, and validated loading.

Every file is written to a temporary name in the destination folder and renamed into
place (``os.replace`` is atomic on POSIX), so an interrupted run never leaves a
half-written ``summary.json``: it leaves no file, or the previous one.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io as _io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "read_json",
    "write_csv",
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
    try:
        folder = ensure_out_dir(p.parent if str(p.parent) else ".")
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


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    The file gets the user's usual mode (0644 under a 022 umask), not the 0600 of a
    temporary file.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 text atomically (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars and arrays (and NaN, as null) into plain JSON values."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def write_json(path: str | os.PathLike, data: Mapping[str, Any], *, kind: str) -> Path:
    """Write a JSON object tagged with ``schema`` and ``kind``, atomically.

    Parameters
    ----------
    path : path-like
        Destination.
    data : mapping
        The content; numpy values and NaN are converted (NaN becomes null).
    kind : str
        What the file is, e.g. ``"parallax_sweep"`` or ``"body_size_model"``.
    """
    payload = {"schema": SCHEMA_VERSION, "kind": kind, **to_jsonable(dict(data))}
    return atomic_write_text(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")


def read_json(path: str | os.PathLike, *, kind: str | tuple[str, ...]) -> dict[str, Any]:
    """Read a file written by :func:`write_json`, checking its schema and kind (one kind,
    or a tuple of the kinds accepted; ``data["kind"]`` says which it is).

    Raises
    ------
    ValueError
        For a missing, corrupt or foreign file, naming the path and what is wrong.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read {str(p)!r}: {exc.strerror}") from None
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
    """Write a tidy CSV (one row per observation) atomically."""
    buf = _io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="raise")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: to_jsonable(row.get(c)) for c in columns})
    return atomic_write_text(path, buf.getvalue())


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """Read a TOML file.

    Raises
    ------
    ValueError
        For a missing or unreadable file, or invalid TOML (with the line), naming the path.
    """
    import tomllib

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read {str(p)!r}: {exc.strerror}") from None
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
        Its columns; a row's other keys are ignored.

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
            self._fh = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._writer = csv.DictWriter(self._fh, fieldnames=self.columns)
            self._writer.writeheader()
            self._fh.flush()

    def append(self, row: Mapping[str, Any]) -> None:
        """Record one row and flush it to disk."""
        self.rows.append(dict(row))
        if self._fh is not None:
            self._writer.writerow({c: to_jsonable(row.get(c)) for c in self.columns})
            self._fh.flush()

    def extend(self, rows) -> None:
        """Record many rows, then flush them to disk once."""
        for row in rows:
            self.rows.append(dict(row))
            if self._fh is not None:
                self._writer.writerow({c: to_jsonable(row.get(c)) for c in self.columns})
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
        (s), ``unit`` and ``description``.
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
            nwbfile.add_trial_column(name=name, description=text)
        for row in content.trials:
            nwbfile.add_trial(**{k: _nwb_value(v) for k, v in row.items()})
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
                    timestamps=np.asarray(s["timestamps"], dtype=float),
                    unit=s["unit"],
                    description=s["description"],
                )
            )
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=".tmp.nwb", dir=p.parent)
    os.close(fd)
    try:
        with pynwb.NWBHDF5IO(tmp, "w") as io_:
            io_.write(nwbfile)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


#: nwbinspector checks that do not apply to a simulation: a model has no age (the
#: inspector asks for ``age`` or ``date_of_birth`` of every subject, for DANDI). We do not
#: invent one; see docs/ecosystem.md.
NWB_INSPECTOR_IGNORE = ("check_subject_age",)


def inspect_nwb(path: str | os.PathLike, *, ignore: Sequence[str] = NWB_INSPECTOR_IGNORE):
    """Run nwbinspector on a file and return its messages (a list).

    The checks in ``NWB_INSPECTOR_IGNORE`` are skipped: a simulated subject has no age.
    Files written by ``write_nwb`` give no CRITICAL or ERROR message (the tests check it).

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


def _nwb_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def to_neo(
    spikes: Mapping[str, tuple],
    *,
    t_stop_ms: float,
    sizes: Mapping[str, int] | None = None,
    name: str = "cx_bodysize",
):
    """Spikes of a decision (or any run) as a ``neo.Block`` of ``SpikeTrain`` objects, in ms.

    Parameters
    ----------
    spikes : mapping of str -> (indices, times in ms)
        Per population (e.g. ``"pb_layer1"``, ``"pb_layer2"``, ``"decision"``).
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
        For no spikes at all, or a spike after ``t_stop_ms``.
    ImportError
        Without neo (the ``nwb`` extra).
    """
    neo = _need("neo", "nwb")
    pq = _need("quantities", "nwb")
    if not spikes or all(np.asarray(t).size == 0 for _, t in spikes.values()) and not sizes:
        raise ValueError(
            "to_neo needs spikes: the run has none (give sizes= to export silent neurons)"
        )
    block = neo.Block(name=name)
    segment = neo.Segment(name="decision")
    block.segments.append(segment)
    for population, (indices, times) in spikes.items():
        i = np.asarray(indices, dtype=int)
        t = np.asarray(times, dtype=float)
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
