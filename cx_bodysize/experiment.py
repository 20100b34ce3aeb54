"""One experiment shape: the :class:`Experiment` base, its registry, and one run-and-write.

An experiment is a function of (config, seed): :meth:`Experiment.run` returns a
:class:`Result` (a summary of plain values, figures to draw, and in-memory data) and writes
nothing itself but the trial tables it appends as it goes (``ctx.table``). One function,
:func:`run_and_write`, does the bookkeeping for every experiment:

1. checks the seed and the config, and the output folder (an empty path, a file, a folder
   holding another experiment's run are refused, the last unless ``force``, which moves
   that run's files into ``DIR/replaced_KIND/``);
2. with ``resume``: keeps a finished run whose ``config.toml`` holds the same experiment,
   seed and config and whose files are those its ``summary.json`` records (their sha256),
   and reruns anything else, saying which file and why (:func:`check_files`);
3. writes ``config.toml`` (which reruns it: ``cx-bodysize NAME --config DIR/config.toml``),
   removes an old ``summary.json``, runs and times the experiment, draws its figures, and
   writes ``summary.json`` last and atomically, with the sha256 of every file of the run
   and of itself (its key ``sha256``).

Experiments join the registry by name (:func:`register`); the body's experiments
(``robot_bridge``) are found through the entry-point group ``cx_bodysize.experiments`` in
``setup.cfg``, so the brain never imports the body. The name is the command-line
subcommand and the summary's ``kind``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.metadata
import inspect
import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cx_bodysize.io import (
    SCHEMA_VERSION,
    RowLog,
    ensure_out_dir,
    read_json,
    read_toml,
    to_jsonable,
    write_json,
    write_toml,
)
from cx_bodysize.validation import ParamError, from_dict, to_dict, upgrade

__all__ = [
    "ENTRY_POINT_GROUP",
    "Experiment",
    "Result",
    "RunContext",
    "Summary",
    "check_files",
    "check_seed",
    "config_document",
    "experiments",
    "get",
    "load_config",
    "names",
    "register",
    "run_alias",
    "run_and_write",
    "write_reproduce_configs",
]

_log = logging.getLogger(__name__)

#: The entry-point group through which packages register experiments.
ENTRY_POINT_GROUP = "cx_bodysize.experiments"
#: Experiments of this package, found without entry points (a checkout that is not installed).
_BUILTIN = {
    "parallax": "cx_bodysize.accuracy:EXPERIMENT",
    "gap": "cx_bodysize.fly.experiment:EXPERIMENT",
}


def check_seed(seed: Any) -> int:
    """A seed as an ``int``; ValueError unless it is an integer >= 0 (booleans refused)."""
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got seed={seed!r}")
    return int(seed)


@dataclass(frozen=True, kw_only=True)
class Summary(Mapping):
    """Base of an experiment's typed summary: the fields of its ``summary.json``.

    Each built-in experiment has its own subclass (``CatchSummary``, ``GapSummary``, ...):
    a frozen dataclass whose fields, with their units, are the keys of ``summary.json``.
    Read it by attribute (``s.v_th_final``) or as a read-only mapping (``s["v_th_final"]``,
    ``s.get``, ``dict(s)``, as the summaries were read before they had types);
    :meth:`to_dict` gives the plain values ``summary.json`` holds and :meth:`from_dict`
    reads them back. The fields below, those of the run, are filled in by
    :func:`run_and_write`; an experiment sets its own.

    Attributes
    ----------
    experiment : str
        The experiment's registered name.
    seed : int or None
        The run's seed.
    config : dict
        The run's config, as plain values (as in ``config.toml``).
    version : str
        The cx_bodysize version that made it.
    rows : dict of str -> int
        Rows written to each table (``NAME.csv``).
    wall_s : float or None, s
        Wall time of the whole run.
    """

    experiment: str = ""
    seed: int | None = None
    config: dict = field(default_factory=dict)
    version: str = ""
    rows: dict = field(default_factory=dict)
    wall_s: float | None = None

    #: The run's fields that ``summary.json`` puts first and last, around the experiment's.
    _HEAD: ClassVar[tuple[str, ...]] = ("experiment", "seed", "config", "version")
    _TAIL: ClassVar[tuple[str, ...]] = ("rows", "wall_s")
    #: Keys of the file, not fields: those :func:`~cx_bodysize.io.write_json` adds, and the
    #: sha256 of the run's files that :func:`run_and_write` records.
    _FILE_KEYS: ClassVar[frozenset[str]] = frozenset({"schema", "kind", "sha256"})

    @classmethod
    def keys_in_order(cls) -> tuple[str, ...]:
        """The keys of ``summary.json``: the run's head, the experiment's fields, the tail."""
        own = [f.name for f in dataclasses.fields(cls) if f.name not in cls._HEAD + cls._TAIL]
        return (*cls._HEAD, *own, *cls._TAIL)

    def __getitem__(self, key: str) -> Any:
        if key not in self._field_names():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self.keys_in_order())

    def __len__(self) -> int:
        return len(self.keys_in_order())

    @classmethod
    def _field_names(cls) -> frozenset[str]:
        return frozenset(f.name for f in dataclasses.fields(cls))

    def to_dict(self) -> dict:
        """The plain values of ``summary.json``, in its order."""
        return {key: getattr(self, key) for key in self.keys_in_order()}

    @classmethod
    def from_dict(cls, data: Mapping) -> Summary:
        """A summary from the values of a ``summary.json`` (its ``schema`` and ``kind`` are
        left out).

        Raises
        ------
        ValueError
            Naming the keys that are not fields of this summary, or the fields it lacks.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"a {cls.__name__} needs a mapping, got {data!r}")
        names = cls._field_names()
        values = {k: v for k, v in data.items() if k not in cls._FILE_KEYS}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"{cls.__name__} has no field(s) {', '.join(unknown)}")
        required = {
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }
        missing = sorted(required - set(values))
        if missing:
            raise ValueError(f"the {cls.__name__} lacks field(s) {', '.join(missing)}")
        return cls(**values)


def _plain_summary(summary: Mapping) -> dict:
    return summary.to_dict() if isinstance(summary, Summary) else dict(summary)


@dataclass
class Result:
    """What one run of an experiment gives.

    Attributes
    ----------
    summary : Summary or dict
        What ``summary.json`` holds: the experiment's :class:`Summary` (a plain dict from an
        experiment that declares none); ``result[key]`` reads it.
    figures : dict of str -> callable
        Figure name -> a function of no arguments returning a ``matplotlib.figure.Figure``,
        drawn into ``NAME.png`` by :func:`run_and_write` (the functions call
        :mod:`cx_bodysize.plotting`, which notebooks can call too).
    data : dict
        In-memory results that are not files (the trained model, the trial rows, ...);
        ``result.NAME`` reads them.
    files : dict of str -> callable
        Other outputs: file name -> a function of its path that writes it (a model, an
        animation), called by :func:`run_and_write` before ``summary.json``.
    resumed : bool
        True if :func:`run_and_write` kept a finished run instead of running it.
    """

    summary: Summary | dict
    figures: dict[str, Callable[[], Any]] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Callable[[Path], Any]] = field(default_factory=dict)
    resumed: bool = False

    def __getitem__(self, key: str) -> Any:
        return self.summary[key]

    def __contains__(self, key: str) -> bool:
        return key in self.summary

    def get(self, key: str, default: Any = None) -> Any:
        """``summary.get(key, default)``."""
        return self.summary.get(key, default)

    def __getattr__(self, name: str) -> Any:
        data = self.__dict__.get("data", {})
        if name in data:
            return data[name]
        raise AttributeError(f"Result has no attribute or data {name!r}")


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass


@dataclass
class RunContext:
    """What an experiment's :meth:`~Experiment.run` gets besides its config and seed.

    Attributes
    ----------
    out : pathlib.Path or None
        The output folder (None: nothing is written).
    engine : str or None
        The engine setting for its networks (:mod:`cx_bodysize.engine`).
    progress : bool
        Whether to show progress bars.
    inputs : dict
        In-memory inputs of this run (a model to go on training, ``animate=True``, ...);
        each experiment says which it takes.
    _tables : dict
        The tables opened by :meth:`table` (internal).
    """

    out: Path | None = None
    engine: str | None = None
    progress: bool = False
    inputs: dict[str, Any] = field(default_factory=dict)
    _tables: dict[str, RowLog] = field(default_factory=dict)

    def table(self, name: str, columns) -> RowLog:
        """A tidy table ``NAME.csv`` in the output folder, appended and flushed row by row."""
        log = RowLog(None if self.out is None else self.out / f"{name}.csv", columns)
        self._tables[name] = log
        return log

    def bar(self, total: int, desc: str, unit: str = "it"):
        """A progress bar (tqdm) when ``progress``, else one that shows nothing."""
        if not self.progress:
            return _NoBar()
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, leave=False)

    def close(self) -> None:
        """Close every table."""
        for log in self._tables.values():
            log.close()

    @property
    def row_counts(self) -> dict[str, int]:
        """Rows written to each table."""
        return {name: len(log.rows) for name, log in self._tables.items()}


class Experiment:
    """The base of every experiment: a name, a config type and :meth:`run`.

    Subclasses set ``name``, ``config_type``, ``title`` and implement
    :meth:`run`; the rest has defaults. Register an instance with :func:`register` (or an
    entry point of the group :data:`ENTRY_POINT_GROUP`).

    Attributes
    ----------
    name : str
        The command-line subcommand and the summary's ``kind``.
    config_type : type
        The frozen, validated dataclass of its config (:mod:`cx_bodysize.validation`).
    title : str
        One line: what it runs and which figure of the paper.
    order : int
        Where :func:`experiments` (and ``reproduce``) puts it.
    tables : dict of str -> tuple of str
        The tables it writes (``NAME.csv``) and their columns.
    summary_type : type or None
        Its :class:`Summary` subclass, the type of ``Result.summary`` (None: a plain dict).
    key_figures : tuple of str
        Summary figures (dotted for nested ones) that a sweep's ``summary.md`` sums up.
    nwb : bool
        Whether its results can be written as NWB (its :meth:`run` then puts an
        ``"nwb"`` function in ``Result.data`` returning a :class:`~cx_bodysize.io.NWBContent`).
    docs_report : str
        The dotted name of its report module, which holds its sections and figures of the
        generated documentation pages (``SECTIONS`` and ``FIGURES``, see
        :mod:`cx_bodysize.pages`); ``""``: none. A name, not an import: only
        ``docs/generate.py`` imports it.
    """

    name: str = ""
    config_type: type = type(None)
    title: str = ""
    order: int = 100
    tables: dict[str, tuple[str, ...]] = {}
    summary_type: type[Summary] | None = None
    key_figures: tuple[str, ...] = ()
    nwb: bool = False
    docs_report: str = ""

    def __repr__(self) -> str:
        return f"<Experiment {self.name!r}: {self.title}>"

    def run(self, config: Any, seed: int, ctx: RunContext) -> Result:
        """Run once with ``config`` and ``seed``; append trial rows through ``ctx.table``."""
        raise NotImplementedError

    def default_config(self) -> Any:
        """The config of a plain ``cx-bodysize NAME`` (default: the config type's defaults)."""
        return self.config_type()

    def warm_up_config(self, config: Any) -> Any | None:
        """A cheap config whose run compiles what a run of ``config`` will need (compiled
        builds, Brian2's Cython extensions), for ``reproduce``'s background warm-up
        (:mod:`cx_bodysize.warmup`); its results are thrown away. None (the default): no
        warm-up, for experiments whose first run compiles little."""
        return None

    def reproduce_runs(self) -> list[tuple[str, Any]]:
        """The runs ``cx-bodysize reproduce`` makes: (sub-folder, config) pairs."""
        return [(self.name, self.default_config())]

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """Markdown lines of ``reproduce``'s report for the runs of :meth:`reproduce_runs`
        (by sub-folder); ``out`` is the report's folder (for extra figures)."""
        return []

    def headline(self, result: Result) -> str:
        """One line saying what a run found, for the command line."""
        return f"{self.name}: done in {result.get('wall_s', math.nan):.1f} s"

    def add_arguments(self, parser) -> None:
        """Command-line options beyond the common ones (``--config``, ``--set``, ...)."""

    def overrides(self, args) -> dict[str, Any]:
        """Config changes (dotted keys) from the options of :meth:`add_arguments`."""
        return {}

    #: The top-level tables a run's ``config.toml`` records beside ``[config]``
    #: (:meth:`recorded_tables`'s keys).
    recorded: tuple[str, ...] = ()

    def recorded_tables(self, config: Any) -> dict[str, Any]:
        """Top-level tables a run's ``config.toml`` records beside ``[config]`` (the keys of
        :attr:`recorded`): what the config names but a file defines (a robot's body
        description), so that the run replays even if that file changes. None by default."""
        return {}

    def replay(self, table: Mapping[str, Any], tables: Mapping[str, Any], where: str) -> dict:
        """The ``[config]`` table to rerun from a ``config.toml`` (at ``where``) that
        records ``tables`` (:meth:`recorded_tables`'s keys), before the config is built
        from it (so a file the config names may be gone); the table itself by default."""
        return dict(table)


# -- the registry -------------------------------------------------------------------------
_REGISTRY: dict[str, Experiment] = {}
_LOADED = [False]


def register(experiment: Experiment, *, replace: bool = False) -> Experiment:
    """Add an experiment to the registry under its name; returns it.

    Raises
    ------
    ValueError
        For a nameless experiment, a config type that is not a dataclass, or a name taken
        by another experiment (unless ``replace``).
    """
    name = getattr(experiment, "name", "")
    if (
        not isinstance(name, str)
        or not name.isidentifier()
        or name in ("reproduce", "sweep", "cache")
    ):
        raise ValueError(
            f"an experiment needs a name that is an identifier and no command, got {name!r}"
        )
    if not dataclasses.is_dataclass(getattr(experiment, "config_type", None)):
        raise ValueError(f"experiment {name!r} needs a dataclass config_type")
    old = _REGISTRY.get(name)
    if old is not None and old is not experiment and not replace:
        raise ValueError(f"an experiment named {name!r} is registered already ({old!r})")
    _REGISTRY[name] = experiment
    return experiment


def _load(target: str) -> Experiment:
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def _discover() -> None:
    if _LOADED[0]:
        return
    _LOADED[0] = True
    found = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        found[ep.name] = ep
    for name, target in _BUILTIN.items():
        if name not in found and name not in _REGISTRY:
            register(_load(target))
    for name, ep in found.items():
        if name in _REGISTRY:
            continue
        try:
            register(ep.load())
        except Exception as exc:  # a broken plug-in must not break the others
            _log.warning(
                "experiment %r (entry point %s) could not be loaded: %s", name, ep.value, exc
            )


def experiments() -> list[Experiment]:
    """Every registered experiment, in their ``order``."""
    _discover()
    return sorted(_REGISTRY.values(), key=lambda e: (e.order, e.name))


def names() -> list[str]:
    """The names of the registered experiments, in their ``order``."""
    return [e.name for e in experiments()]


def get(name: str | Experiment) -> Experiment:
    """The experiment of that name (or the experiment itself).

    Raises
    ------
    ValueError
        For an unknown name, naming the known ones.
    """
    if isinstance(name, Experiment):
        return name
    _discover()
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown experiment {name!r}; the experiments are: {', '.join(names())}"
        ) from None


# -- config files -------------------------------------------------------------------------
def config_document(
    experiment: Experiment, seed: int | None, config: Any, *, record: bool = False
) -> dict:
    """The TOML document of a run: ``experiment``, ``seed`` and the ``[config]`` table;
    with ``record``, also the experiment's :meth:`Experiment.recorded_tables` (a run's
    ``config.toml``)."""
    from cx_bodysize import __version__

    doc = {"experiment": experiment.name, "version": __version__}
    if seed is not None:
        doc["seed"] = int(seed)
    doc["config"] = to_dict(config)
    if record:
        doc.update(experiment.recorded_tables(config))
    return doc


def load_config(
    path: str | os.PathLike, experiment: str | Experiment | None = None
) -> tuple[Experiment, int | None, Any]:
    """Read a config file: ``(experiment, seed or None, config)``.

    The file holds ``experiment = "NAME"`` (optional when ``experiment`` is given), an
    optional ``seed``, and a ``[config]`` table of the experiment's config fields (nested
    tables for nested dataclasses); missing fields take their defaults.

    Raises
    ------
    ValueError
        For a missing or invalid file, an unknown top-level key, a file of another
        experiment, an unknown config key (naming the valid ones), a wrong type or a bad
        value: every message names the file, the key and the value.
    """
    where = str(path)
    doc = read_toml(path)
    known = {"experiment", "seed", "config", "version"}
    named_exp = experiment if experiment is not None else doc.get("experiment")
    try:
        recorded = get(named_exp).recorded if isinstance(named_exp, str | Experiment) else ()
    except ValueError:  # an unknown experiment: said below
        recorded = ()
    unknown = sorted(set(doc) - known - set(recorded))
    if unknown:
        raise ValueError(
            f"{where}: unknown key {unknown[0]!r}; a config file holds experiment, seed and [config]"
        )
    named = doc.get("experiment")
    if experiment is not None:
        exp = get(experiment)
        if named is not None and named != exp.name:
            raise ValueError(
                f"{where}: this file configures experiment {named!r}, not {exp.name!r}"
            )
    elif named is None:
        raise ValueError(f"{where}: no 'experiment' key says which experiment it configures")
    else:
        try:
            exp = get(named)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    seed = doc.get("seed")
    if seed is not None:
        try:
            seed = check_seed(seed)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    table = doc.get("config", {})
    tables = {k: doc[k] for k in exp.recorded if k in doc}
    if tables and isinstance(table, Mapping):
        table = exp.replay(table, tables, where)
    try:
        config = from_dict(exp.config_type, table, source=where, prefix="config.")
    except ParamError as exc:
        raise ValueError(str(exc)) from None
    return exp, seed, config


# -- run and write --------------------------------------------------------------------------
#: The key of ``summary.json`` that records the sha256 of every file of the run (by name)
#: and, under ``"summary.json"``, of the summary itself without that entry.
SHA256_KEY = "sha256"
_SELF = "summary.json"


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _summary_sha256(data: Mapping) -> str:
    """The sha256 of a summary's content (its own entry of ``sha256`` left out): of its
    canonical JSON, which reading the file and writing it again gives unchanged."""
    body = dict(data)
    hashes = body.get(SHA256_KEY)
    if isinstance(hashes, Mapping):
        body[SHA256_KEY] = {k: v for k, v in hashes.items() if k != _SELF}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _rows_in(path: Path) -> int | None:
    try:
        with open(path, encoding="utf-8") as fh:
            return sum(1 for _ in fh) - 1
    except (OSError, UnicodeDecodeError):
        return None


def _intact(out: Path, experiment: Experiment) -> tuple[dict | None, str]:
    """The summary of the finished run in ``out`` if every file it records is as it was
    written, else (None, which file and why)."""
    try:
        summary = read_json(out / _SELF, kind=experiment.name)
    except ValueError as exc:
        return None, str(exc)
    hashes = summary.get(SHA256_KEY)
    if hashes is None:
        return None, (
            f"{_SELF} records no sha256 of the run's files (it was written before cx_bodysize "
            "recorded them), so they cannot be checked"
        )
    if not isinstance(hashes, Mapping) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in hashes.items()
    ):
        return None, f"{_SELF}'s {SHA256_KEY} is not a table of file names and digests"
    if hashes.get(_SELF) != _summary_sha256(summary):
        return None, f"{_SELF} changed since it was written (its content is not its sha256)"
    rows = summary.get("rows")
    if not isinstance(rows, Mapping):
        return None, f"{_SELF} has no table of rows"
    unrecorded = sorted(f"{name}.csv" for name in rows if f"{name}.csv" not in hashes)
    if unrecorded:
        return None, f"{_SELF} records no sha256 of {unrecorded[0]}"
    for name, digest in hashes.items():
        if name == _SELF:
            continue
        path = out / name
        if Path(name).name != name or name in ("", ".", ".."):
            return None, f"{_SELF} records a file outside its folder ({name!r})"
        if not path.is_file():
            return None, f"{name} is missing (recorded in {_SELF})"
        if _file_sha256(path) == digest:
            continue
        if path.stat().st_size == 0:
            return None, f"{name} is empty, not as {_SELF} recorded it"
        table = name[: -len(".csv")] if name.endswith(".csv") else None
        count = rows.get(table)
        if isinstance(count, int):
            lines = _rows_in(path)
            if lines is not None and lines != count:
                return None, f"{name} has {lines} rows, its summary {count}"
        return None, f"{name} changed since {_SELF} was written"
    return summary, ""


def check_files(folder: str | os.PathLike, experiment: str | Experiment) -> str:
    """Why the finished run in ``folder`` cannot be kept ('' if it can), by its files alone.

    Its ``summary.json`` must be one of ``experiment``, unchanged since it was written (it
    records its own sha256), and every file it records (``config.toml``, the tables, the
    model, the figures, ``run.nwb``) there with the sha256 recorded. A summary without
    these records (written before they were) cannot be checked and is not kept. The same
    check as ``--resume``'s (:func:`run_and_write`), for the sweeps' tasks.

    Returns
    -------
    str
        One clause naming the file and what is wrong with it (``"trials.csv changed since
        summary.json was written"``), or ``''``.
    """
    return _intact(Path(folder), get(experiment))[1]


def _same_run(out: Path, experiment: Experiment, seed: int, config: Any) -> tuple[dict | None, str]:
    """The finished summary in ``out`` if it is this very run, else (None, why not)."""
    summary, why = _intact(out, experiment)
    if summary is None:
        return None, why
    try:
        doc = read_toml(out / "config.toml")
    except ValueError as exc:
        return None, str(exc)
    want = config_document(experiment, seed, config, record=True)
    if doc.get("seed") != seed:
        return None, f"it was run with seed {doc.get('seed')!r} (its config.toml), not {seed}"
    if summary.get("seed") != seed:
        return None, f"its {_SELF} says seed {summary.get('seed')!r}, its config.toml {seed}"
    if doc.get("experiment") != experiment.name:
        return None, f"it holds experiment {doc.get('experiment')!r}"
    if doc.get("version") != want["version"]:
        return None, f"it was made by cx_bodysize {doc.get('version')!r}, not {want['version']!r}"
    have = doc.get("config")
    if isinstance(have, Mapping):  # the keys a class moved are the same config
        try:
            have = dict(upgrade(experiment.config_type, have, warn=False))
        except ValueError as exc:
            return None, f"its config.toml does not fit: {exc}"
        for key, value in getattr(experiment.config_type, "implicit", {}).items():
            table, leaf = key.split(".")  # what the layout of before could not set
            if isinstance(have.get(table), Mapping):
                have[table] = {leaf: value, **have[table]}
    diff = _first_difference(have, want["config"])
    if diff is not None:
        return None, f"its config differs ({diff})"
    for key in experiment.recorded:
        diff = _first_difference(doc.get(key), want.get(key))
        if diff is not None:
            return None, f"its [{key}] differs ({key}.{diff})"
    return summary, ""


def _first_difference(a: Any, b: Any, key: str = "") -> str | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{key}{k}.")
            if d is not None:
                return d
        return None
    if isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_difference(x, y, f"{key}{i}.")
            if d is not None:
                return d
        return None
    same = a == b or (
        isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    )
    return None if same else f"{key[:-1] or 'config'}: {a!r} there, {b!r} asked for"


def _owner(out: Path) -> tuple[str | None, bool]:
    """The experiment whose run ``out`` holds, and whether it finished: the ``kind`` of its
    ``summary.json``, else the ``experiment`` of its ``config.toml`` (an unfinished run, or
    a damaged summary); (None, False) for a folder of no run."""
    summary, config = out / _SELF, out / "config.toml"
    kind = None
    if summary.exists():
        try:
            kind = json.loads(summary.read_text(encoding="utf-8")).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
    if isinstance(kind, str) and kind:
        return kind, True
    if config.exists():
        try:
            named = read_toml(config).get("experiment")
        except ValueError:
            named = None
        if isinstance(named, str) and named:
            return named, summary.exists()
    return (None, True) if summary.exists() else (None, False)


def _check_out(out: Path, experiment: Experiment, force: bool) -> tuple[str | None, bool]:
    """ValueError if ``out`` holds another experiment's run and not ``force``; returns its
    owner and whether it finished (``(None, False)`` for a folder of no run)."""
    owner, finished = _owner(out)
    if owner == experiment.name or (owner is None and not finished) or force:
        return owner, finished
    if owner is None:
        raise ValueError(
            f"{str(out)!r} holds a summary.json of no run it can read, and no config.toml: "
            "choose another output folder, or give --force (force=True) to replace it"
        )
    what = "the results" if finished else "an unfinished run"
    raise ValueError(
        f"{str(out)!r} holds {what} of {owner!r}, not {experiment.name!r}: choose another "
        "output folder, or give --force (force=True) to move them into a sub-folder"
    )


def _move_aside(out: Path, owner: str) -> tuple[Path, list[str]]:
    """Move every file of ``out`` (not its folders) into a new ``out/replaced_OWNER[_N]/``."""
    stem = f"replaced_{owner}" if owner.isidentifier() else "replaced_run"
    dest, n = out / stem, 1
    while dest.exists() or dest.is_symlink():
        n += 1
        dest = out / f"{stem}_{n}"
    names = sorted(p.name for p in out.iterdir() if p.is_symlink() or not p.is_dir())
    dest.mkdir()
    for name in names:
        os.replace(out / name, dest / name)
    return dest, names


def _recorded(out: Path, experiment: Experiment) -> set[str]:
    """The files that an unchanged ``summary.json`` of this experiment in ``out`` records
    (none if it was edited: its list is not to be trusted with removals)."""
    try:
        summary = read_json(out / _SELF, kind=experiment.name)
    except ValueError:
        return set()
    hashes = summary.get(SHA256_KEY)
    if not isinstance(hashes, Mapping) or hashes.get(_SELF) != _summary_sha256(summary):
        return set()
    return {
        k
        for k, v in hashes.items()
        if isinstance(k, str) and isinstance(v, str) and Path(k).name == k and k != _SELF
    }


def _write_summary(out: Path, exp: Experiment, summary: Mapping, written: list[str]) -> None:
    """``summary.json``, last, with the sha256 of the files ``written`` and of itself."""
    hashes = {
        name: _file_sha256(out / name) for name in dict.fromkeys(written) if (out / name).is_file()
    }
    body = to_jsonable(_plain_summary(summary))
    body[SHA256_KEY] = hashes
    body[SHA256_KEY][_SELF] = _summary_sha256({"schema": SCHEMA_VERSION, "kind": exp.name, **body})
    write_json(out / _SELF, body, kind=exp.name)


def run_and_write(
    experiment: str | Experiment,
    config: Any = None,
    seed: int = 0,
    out_dir: str | os.PathLike | None = None,
    *,
    engine: str | None = None,
    resume: bool = False,
    force: bool = False,
    figures: bool = True,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
    inputs: Mapping[str, Any] | None = None,
    nwb: bool = False,
) -> Result:
    """Run an experiment and write its folder; the one path of every command and sweep task.

    Parameters
    ----------
    experiment : str or Experiment
        A registered name or the experiment.
    config : dataclass, optional
        Its config (default: :meth:`Experiment.default_config`).
    seed : int, >= 0
    out_dir : path-like, optional
        Where to write ``config.toml``, the tables, the figures and, last, ``summary.json``
        (with the sha256 of every other file and of itself); nothing is written if None.
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    resume : bool
        Keep a finished run of the same experiment, seed and config in ``out_dir`` whose
        files are those its ``summary.json`` records (:func:`check_files`); anything else
        is rerun, and ``say`` gets which file or setting differs.
    force : bool
        Write into a folder that holds another experiment's run: its files are moved into
        ``out_dir/replaced_KIND/`` first (``say`` gets which), so that no folder holds two.
    figures : bool
        Draw the figures (with ``out_dir``).
    progress : bool
        Show progress bars.
    say : callable, optional
        Gets one line for each decision worth telling (a resumed run, a rerun and why, the
        files moved aside or removed).
    inputs : mapping, optional
        In-memory inputs for the experiment (``RunContext.inputs``). A run given inputs
        is never resumed (they are not in its config).
    nwb : bool
        Also write ``run.nwb`` (pynwb, the ``nwb`` extra) beside ``summary.json``. An output
        option, not part of the config: it changes no result.

    Returns
    -------
    Result
        ``resumed`` is True if a finished run was kept (its figures and data are then not
        available: only the summary).

    Raises
    ------
    ValueError
        Before any work, for a bad seed, a config of the wrong type, or an output folder
        that cannot be used.
    """
    exp = get(experiment)
    seed = check_seed(seed)
    config = exp.default_config() if config is None else config
    if not isinstance(config, exp.config_type):
        raise ValueError(
            f"config of {exp.name!r} must be a {exp.config_type.__name__}, got {config!r}"
        )
    if nwb:
        if not exp.nwb:
            raise ValueError(f"experiment {exp.name!r} has no NWB export")
        from cx_bodysize.io import _need

        _need("pynwb", "nwb")
        if out_dir is None:
            raise ValueError("nwb=True needs an output folder (out_dir) for run.nwb")
    out = None
    previous: set[str] = set()
    if out_dir is not None:
        out = ensure_out_dir(out_dir)
        owner, _ = _check_out(out, exp, force)
        if owner is not None and owner != exp.name:
            dest, moved = _move_aside(out, owner)
            _tell(
                say,
                f"{exp.name} in {out}: --force: moved the {owner} run's files ({', '.join(moved)}) to {dest}",
            )
        if resume and not inputs:
            summary, why = _same_run(out, exp, seed, config)
            if summary is not None and nwb and "run.nwb" not in summary[SHA256_KEY]:
                summary, why = None, "it has no run.nwb, and nwb=True (--nwb) asks for one"
            if summary is not None and exp.summary_type is not None:
                try:
                    summary = exp.summary_type.from_dict(summary)
                except (TypeError, ValueError) as exc:
                    summary, why = None, f"its summary.json does not fit: {exc}"
            if summary is not None:
                _tell(
                    say,
                    f"{exp.name} in {out}: finished before with this config and seed, and its "
                    "files are as summary.json recorded them: kept",
                )
                return Result(summary=summary, resumed=True)
            if (out / _SELF).exists():
                _tell(say, f"{exp.name} in {out}: {why}: rerunning")
        previous = _recorded(out, exp)
        (out / _SELF).unlink(missing_ok=True)
        write_toml(
            out / "config.toml",
            config_document(exp, seed, config, record=True),
            header=f"cx-bodysize {exp.name}: rerun with `cx-bodysize {exp.name} --config THIS_FILE`",
        )
    ctx = RunContext(out=out, engine=engine, progress=progress, inputs=dict(inputs or {}))
    t0 = time.perf_counter()
    try:
        result = exp.run(config, seed, ctx)
    finally:
        ctx.close()
    wall = time.perf_counter() - t0
    from cx_bodysize import __version__

    run = {"experiment": exp.name, "seed": seed, "config": to_dict(config), "version": __version__}
    if isinstance(result.summary, Summary):
        result.summary = dataclasses.replace(
            result.summary, **run, rows=ctx.row_counts, wall_s=wall
        )
    else:  # an experiment without a Summary type
        result.summary = {**run, **result.summary, "rows": ctx.row_counts, "wall_s": wall}
    if out is not None:
        written = ["config.toml", *(f"{name}.csv" for name in ctx._tables)]
        if figures:
            from cx_bodysize.plotting import save_figure

            for name, draw in result.figures.items():
                save_figure(draw(), out / f"{name}.png")
                written.append(f"{name}.png")
        for name, write in result.files.items():
            write(out / name)
            written.append(name)
        if nwb:
            from cx_bodysize.io import write_nwb

            toml_text = (out / "config.toml").read_text(encoding="utf-8")
            write_nwb(
                out / "run.nwb",
                result.data["nwb"](),
                experiment=exp.name,
                seed=seed,
                config_text=toml_text,
                description=f"cx_bodysize {exp.name}: {exp.title}",
            )
            written.append("run.nwb")
        # Files of the run this one replaced that it did not write again (a run.nwb, a
        # figure): left there, they would sit beside a summary of another run.
        stale = sorted(n for n in previous - set(written) if (out / n).is_file())
        for name in stale:
            (out / name).unlink()
        if stale:
            _tell(say, f"{exp.name} in {out}: removed the previous run's {', '.join(stale)}")
        _write_summary(out, exp, result.summary, written)
    return result


_ALIAS_DOC = """{summary}

Parameters
----------
config : {config}, optional
    Default: the experiment's (``{config}()``).
seed : int, >= 0
    {seed}
out_dir : path-like, optional
    Where to write ``config.toml``, {writes} and, last, ``summary.json``.
    Nothing is written if None.
engine : str, optional
    See :mod:`cx_bodysize.engine`.
progress : bool
    Show progress bars on the terminal.
figures : bool
    Draw the PNG figures (with ``out_dir``).
{inputs}
Returns
-------
Result
    {returns}

Notes
-----
``{name}(...)`` is ``run_and_write("{experiment}", ...)``
(:func:`~cx_bodysize.experiment.run_and_write`), the run of ``cx-bodysize {experiment}``.
"""


def _doc_text(text: str, indent: str = "    ") -> str:
    """``text`` cleaned (:func:`inspect.cleandoc`), its lines after the first indented for
    a numpydoc entry."""
    return ("\n" + indent).join(inspect.cleandoc(text).splitlines())


def run_alias(
    experiment: Experiment,
    name: str,
    summary: str,
    *,
    seed: str,
    writes: str,
    returns: str,
    inputs: Mapping[str, tuple[Any, str, str]] | None = None,
) -> Callable[..., Result]:
    """A named, documented :func:`run_and_write` of one experiment (``run_catch``, ...).

    The function is ``name(config=None, seed=0, out_dir=None, *, engine=None,
    progress=False, figures=True, **inputs)``; its docstring is ``summary`` and the
    parameters every run has, with what ``seed`` seeds, what the run ``writes`` and what it
    ``returns``. ``inputs`` are its in-memory inputs (``RunContext.inputs``): each keyword
    with its default, its type and its description; one given a value other than its
    default is passed on (a run given one is never resumed).
    """
    extra = dict(inputs or {})
    config_type = experiment.config_type

    kw_only = inspect.Parameter.KEYWORD_ONLY
    positional = inspect.Parameter.POSITIONAL_OR_KEYWORD
    params = [
        inspect.Parameter("config", positional, default=None, annotation=config_type | None),
        inspect.Parameter("seed", positional, default=0, annotation=int),
        inspect.Parameter("out_dir", positional, default=None, annotation=str | Path | None),
        inspect.Parameter("engine", kw_only, default=None, annotation=str | None),
        inspect.Parameter("progress", kw_only, default=False, annotation=bool),
        inspect.Parameter("figures", kw_only, default=True, annotation=bool),
        *(inspect.Parameter(k, kw_only, default=d) for k, (d, _, _) in extra.items()),
    ]
    signature = inspect.Signature(params, return_annotation=Result)

    # No defaults in the def: the signature is ``signature`` (and Sphinx shows it so).
    def run(*args, **kw):
        try:
            bound = signature.bind(*args, **kw)
        except TypeError as exc:
            raise TypeError(f"{name}(): {exc}") from None
        bound.apply_defaults()
        a = bound.arguments
        return run_and_write(
            experiment,
            a["config"],
            a["seed"],
            a["out_dir"],
            engine=a["engine"],
            progress=a["progress"],
            figures=a["figures"],
            inputs={k: a[k] for k, (default, _, _) in extra.items() if a[k] is not default},
        )

    run.__signature__ = signature
    run.__name__ = run.__qualname__ = name
    run.__module__ = type(experiment).__module__
    run.__doc__ = _ALIAS_DOC.format(
        summary=inspect.cleandoc(summary),
        config=config_type.__name__,
        seed=_doc_text(seed),
        writes=_doc_text(writes),
        returns=_doc_text(returns),
        inputs="".join(
            f"{k} : {kind}\n    {_doc_text(text)}\n" for k, (_, kind, text) in extra.items()
        ),
        name=name,
        experiment=experiment.name,
    )
    return run


def _tell(say: Callable[[str], None] | None, line: str) -> None:
    _log.info("%s", line)
    if say is not None:
        say(line)


def write_reproduce_configs(folder: str | os.PathLike, seed: int = 0) -> list[Path]:
    """Write one TOML file per run of ``reproduce`` (``configs/`` holds these); returns them.

    Each file lists every config field with its value, so that it documents the knobs; the
    tests check that ``configs/`` matches what ``reproduce`` runs.
    """
    root = ensure_out_dir(folder)
    written = []
    for exp in experiments():
        for name, config in exp.reproduce_runs():
            doc = config_document(exp, seed, config)
            doc.pop("version")
            header = (
                f"{exp.title[0].upper()}{exp.title[1:]}.\n\n"
                f"Run it: cx-bodysize {exp.name} --config {root.name}/{name}.toml --out results/{name}\n"
                "Every field of [config] is listed with its value (see the docs for what each means)."
            )
            written.append(write_toml(root / f"{name}.toml", doc, header=header))
    return written
