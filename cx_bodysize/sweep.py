"""Sweeps of any registered experiment over configs and seeds, on Dask.

A sweep is a grid of config changes times a list of seeds. Each (config, seed) is one task:
one :func:`~cx_bodysize.experiment.run_and_write` into ``DIR/runs/<key>/`` (the same path
as a single run, so a task's folder holds its ``config.toml``, tables, figures and
``summary.json``), where the key is a readable digest of the config and the seed. The
tasks run on :mod:`dask.distributed`: an embedded ``LocalCluster`` (worker processes, one
thread each, as many as cores) by default, or any cluster by its scheduler's address.

``DIR/sweep.toml`` records the spec; ``DIR/results.parquet`` and ``DIR/results.csv`` hold
one row per task (its grid values, seed, status and every scalar of its summary), rewritten
atomically as tasks finish; ``DIR/summary.md`` and ``DIR/figures/`` sum them up. A task
that raises is recorded as failed (its folder keeps ``traceback.txt``) and the sweep goes
on; a task whose worker dies is retried once; ``resume=True`` runs only what is missing or
failed (or whose ``summary.json`` or tables are gone or damaged), and only for the same spec.

Bad input is refused in one line before any work: a grid key or value given twice, more
than :data:`MAX_SEEDS` seeds or :data:`MAX_TASKS` tasks (10,000 each, counted before any is
made), a tolerance of a figure the experiment's summary lacks, an output folder that holds
files of no sweep (unless ``force``), and a ``--scheduler`` that is no Dask scheduler
(within :data:`SCHEDULER_TIMEOUT_S`).

    cx-bodysize sweep catch --seeds 0-19 --grid tool_length_m=0,0.06,0.12 --out DIR
    cx-bodysize sweep --file sweeps/reach.toml --out DIR

``docs/sweeps.md`` shows how to run it on several machines and on SLURM.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io as _io
import itertools
import json
import math
import os
import re
import sys
import time
import traceback
import typing
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cx_bodysize import experiment as _experiment
from cx_bodysize.io import (
    atomic_write_bytes,
    atomic_write_text,
    ensure_out_dir,
    read_json,
    read_toml,
    write_toml,
)
from cx_bodysize.validation import ParamError, replace, to_dict

__all__ = [
    "MAX_SEEDS",
    "MAX_TASKS",
    "SCHEDULER_TIMEOUT_S",
    "SweepSpec",
    "SweepResult",
    "parse_seeds",
    "parse_grid_item",
    "load_spec",
    "tasks_of",
    "figures_of",
    "run_task",
    "warm_worker",
    "run_sweep",
    "max_workers",
    "summarise",
]

#: Timing columns, left out when two sweeps' tables are compared.
TIMING_COLUMNS = ("wall_s", "learn_wall_s", "development_s", "network_s", "task_s")

#: The most tasks (grid points times seeds) one sweep runs. Each task is a folder of its own
#: and a row of ``results.parquet``, rewritten as each task finishes: a larger study is
#: several sweeps (one per part of the grid, or per block of seeds).
MAX_TASKS = 10_000
#: The most seeds one sweep takes (``--seeds``, ``seeds =``): a sweep of one config.
MAX_SEEDS = MAX_TASKS
#: Seconds that ``--scheduler`` is given to answer as a Dask scheduler (connect, handshake
#: and its identity); the connection itself is given 2 s less.
SCHEDULER_TIMEOUT_S = 6.0


# -- the spec -----------------------------------------------------------------------------------
def parse_seeds(value: Any, what: str = "seeds") -> tuple[int, ...]:
    """Seeds from ``"0-19"``, ``"0-4,7,9"``, an int or a list of ints (all >= 0, no repeats,
    at most :data:`MAX_SEEDS`).

    Parameters
    ----------
    value : str, int or sequence of int
    what : str
        How the messages name the field (``"--seeds"`` on the command line).

    Raises
    ------
    ValueError
        For a malformed range, a negative seed, a repeat, an empty list, or more than
        :data:`MAX_SEEDS` seeds (counted before any is made: "--seeds 0-99999999999 gives
        100,000,000,000 seeds; at most 10,000").
    """
    if isinstance(value, str):
        ranges = []
        for part in value.split(","):
            part = part.strip()
            m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
            if not m:
                raise ValueError(
                    f"{what} must look like '0-19' or '0-4,7,9', got {value!r} (bad part {part!r})"
                )
            lo = int(m.group(1))
            hi = int(m.group(2)) if m.group(2) is not None else lo
            if hi < lo:
                raise ValueError(f"{what}: the range {part!r} runs backwards, in {value!r}")
            ranges.append(range(lo, hi + 1))
        total = sum(r.stop - r.start for r in ranges)  # counted before any seed is made
        if total > MAX_SEEDS:
            raise ValueError(f"{what} {value} gives {total:,} seeds; at most {MAX_SEEDS:,}")
        seeds = [s for r in ranges for s in r]
    elif isinstance(value, int | np.integer) and not isinstance(value, bool):
        seeds = [int(value)]
    elif isinstance(value, Sequence):
        if len(value) > MAX_SEEDS:
            raise ValueError(f"{what}: a list of {len(value):,} seeds; at most {MAX_SEEDS:,}")
        seeds = [_experiment.check_seed(s) for s in value]
    else:
        raise ValueError(
            f"{what} must be a range string, an integer or a list of integers, got {value!r}"
        )
    if not seeds:
        raise ValueError(f"{what} are empty")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{what} repeat: {value!r}")
    return tuple(_experiment.check_seed(s) for s in seeds)


def _toml_value(text: str) -> Any:
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_grid_item(text: str) -> tuple[str, tuple]:
    """``"KEY=V1,V2,..."`` as ``(key, (v1, v2, ...))``, each value read as TOML (else a string).

    Raises
    ------
    ValueError
        For a missing ``=``, no values or a value given twice (``balls=2,2``).
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"a grid is KEY=V1,V2,..., got {text!r}")
    values = tuple(_toml_value(v.strip()) for v in raw.split(",") if v.strip())
    if not values:
        raise ValueError(f"the grid {key!r} has no values ({text!r})")
    _check_grid_values(key, values)
    return key, values


def _check_grid_values(key: str, values: Sequence) -> None:
    """ValueError if a grid value comes twice: both would run one task into one folder."""
    for i, v in enumerate(values):
        if any(v == w for w in values[:i]):
            raise ValueError(
                f"the grid {key!r} gives the value {v!r} twice ({key}={','.join(map(str, values))}): "
                "give each value once"
            )


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Attributes
    ----------
    experiment : str
        A registered experiment's name.
    seeds : tuple of int
        The seeds of every config.
    grid : tuple of (str, tuple)
        Config fields (dotted for nested ones) and the values each takes; the sweep runs
        their product (in this order, the last fastest).
    base : dict
        Config changes for every task (dotted keys), on top of the experiment's default
        config.
    tolerance : dict of str -> float
        Figures of the summary and the largest absolute value counted as within
        tolerance (``summary.md`` gives the fraction of seeds within it).
    """

    experiment: str
    seeds: tuple[int, ...]
    grid: tuple[tuple[str, tuple], ...] = ()
    base: dict = field(default_factory=dict)
    tolerance: dict = field(default_factory=dict)

    def to_document(self) -> dict:
        """The spec as a TOML document (``sweep.toml``)."""
        return {
            "experiment": self.experiment,
            "seeds": list(self.seeds),
            "base": dict(self.base),
            "grid": {k: list(v) for k, v in self.grid},
            "tolerance": dict(self.tolerance),
        }

    @classmethod
    def from_document(cls, doc: Mapping, source: str = "") -> SweepSpec:
        """Read a spec from a TOML document (the format of ``sweep.toml`` and ``--file``).

        Raises
        ------
        ValueError
            For unknown keys, a missing experiment or malformed seeds and grids.
        """
        where = f"{source}: " if source else ""
        unknown = sorted(set(doc) - {"experiment", "seeds", "base", "grid", "tolerance", "config"})
        if unknown:
            raise ValueError(
                f"{where}unknown key {unknown[0]!r}; a sweep file holds experiment, seeds, "
                "[base], [grid] and [tolerance]"
            )
        if "experiment" not in doc:
            raise ValueError(f"{where}no 'experiment' key says which experiment to sweep")
        try:
            grid = tuple(
                (k, tuple(v) if isinstance(v, list | tuple) else (v,))
                for k, v in dict(doc.get("grid", {})).items()
            )
            base = _flatten(doc.get("base", {}))
            base.update(_flatten(doc.get("config", {})))
            return cls(
                doc["experiment"],
                parse_seeds(doc.get("seeds", "0")),
                grid,
                base,
                {k: float(v) for k, v in dict(doc.get("tolerance", {})).items()},
            )
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{where}{exc}") from None


def _flatten(table: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, v in table.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep file (TOML: ``experiment``, ``seeds``, ``[base]``, ``[grid]``, ``[tolerance]``)."""
    return SweepSpec.from_document(read_toml(path), str(path))


# -- tasks ---------------------------------------------------------------------------------------
def _slug(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return re.sub(r"[^A-Za-z0-9.+-]", "_", text)[:24]


def _config_digest(config: Any) -> str:
    """The sha256 of the config as plain data: its ``digest_form()`` if it has one (a
    layout of before that it keeps its key in, `robot_bridge.tasks.base.HasPlasticity`)."""
    form = getattr(config, "digest_form", None)
    data = form() if callable(form) else to_dict(config)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _task_key(point: Mapping[str, Any], seed: int, config: Any, digest: str = "") -> str:
    """A readable digest: the grid values, the seed, and a hash of the whole config
    (``digest``, if it was computed already)."""
    digest = (digest or _config_digest(config))[:8]
    readable = "_".join(f"{k.split('.')[-1]}-{_slug(v)}" for k, v in point.items())
    return f"{readable + '_' if readable else ''}seed{seed:03d}_{digest}"


def tasks_of(spec: SweepSpec) -> list[dict]:
    """Every task of a spec, checked: its key, config, seed and grid values.

    Raises
    ------
    ValueError
        Before anything runs: for an unknown experiment (naming the known ones), an unknown
        config key (naming the valid ones), a value the config rejects (its own message,
        with the key), an empty grid, a grid key or value given twice, two grid points of
        one config, more than :data:`MAX_TASKS` tasks (counted before any is made), or a
        tolerance of a figure the experiment's summary lacks (naming its figures).
    """
    exp = _experiment.get(spec.experiment)
    try:
        base = (
            replace(exp.default_config(), spec.base, source="the sweep's base")
            if spec.base
            else exp.default_config()
        )
    except ParamError as exc:
        raise ValueError(str(exc)) from None
    for key, values in spec.grid:
        if not values:
            raise ValueError(f"the grid {key!r} has no values")
        _check_grid_values(key, values)
    keys = [k for k, _ in spec.grid]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        given = "; ".join(f"{k}={','.join(map(str, v))}" for k, v in spec.grid if k == twice[0])
        raise ValueError(
            f"the grid key {twice[0]!r} is given twice ({given}): give it once, with all its values"
        )
    n_tasks = math.prod(len(v) for _, v in spec.grid) * len(spec.seeds)
    if n_tasks > MAX_TASKS:
        sizes = " x ".join(
            [*(f"{len(v):,} {k}" for k, v in spec.grid), f"{len(spec.seeds):,} seeds"]
        )
        raise ValueError(
            f"the sweep has {n_tasks:,} tasks ({sizes}); at most {MAX_TASKS:,}: "
            "split it into several sweeps"
        )
    _check_tolerance(exp, spec.tolerance)
    tasks = []
    points: dict[str, dict] = {}
    for combo in itertools.product(*(values for _, values in spec.grid)):
        point = dict(zip(keys, combo, strict=True))
        try:
            config = replace(base, point, source="the sweep's grid") if point else base
        except ParamError as exc:
            raise ValueError(str(exc)) from None
        digest = _config_digest(config)
        if digest in points:
            raise ValueError(
                f"the grid points {points[digest]} and {point} give the same config (one "
                "task folder for both): give each config once"
            )
        points[digest] = point
        for seed in spec.seeds:
            tasks.append(
                {
                    "key": _task_key(point, seed, config, digest),
                    "experiment": exp.name,
                    "module": type(exp).__module__,
                    "config": config,
                    "seed": seed,
                    "point": point,
                }
            )
    return tasks


def figures_of(experiment: str | _experiment.Experiment) -> tuple[str, ...]:
    """The summary figures a sweep can give a tolerance for: the experiment's
    ``key_figures`` (dotted ones included) and every number field of its summary type."""
    exp = _experiment.get(experiment)
    names = list(exp.key_figures)
    if exp.summary_type is not None:
        try:
            hints = typing.get_type_hints(exp.summary_type)
        except Exception:  # an annotation that does not resolve: its key figures only
            hints = {}
        skip = set(_experiment.Summary._HEAD + _experiment.Summary._TAIL)
        for f in dataclasses.fields(exp.summary_type):
            if f.name not in skip and f.name not in names and _is_number(hints.get(f.name)):
                names.append(f.name)
    return tuple(names)


def _is_number(hint: Any) -> bool:
    if hint in (int, float):
        return True
    args = typing.get_args(hint)
    return bool(args) and all(a in (int, float, type(None)) for a in args)


def _check_tolerance(exp, tolerance: Mapping[str, Any]) -> None:
    known = figures_of(exp)
    for name, tol in tolerance.items():
        if name not in known:
            raise ValueError(
                f"tolerance figure {name!r} is not a figure of {exp.name}; its figures are: "
                + (", ".join(known) or "none (it names no key figures and has no summary type)")
            )
        if (
            isinstance(tol, bool)
            or not isinstance(tol, int | float)
            or not (math.isfinite(tol) and tol >= 0)
        ):
            raise ValueError(f"tolerance {name} must be a finite number >= 0, got {tol!r}")


def _scalars(summary: Mapping, prefix: str = "") -> dict:
    """Every scalar of a summary (numbers, strings, booleans), nested dicts as dotted keys."""
    out = {}
    for k, v in summary.items():
        if k in ("config", "rows", "experiment", "seed"):
            continue
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_scalars(v, f"{name}."))
        elif isinstance(v, bool | int | float | str) or v is None:
            out[name] = v
    return out


def warm_worker() -> None:
    """Import Brian2 and the registered experiments on a worker (``client.run(warm_worker)``).

    Returns None: a function run by ``client.run`` sends its result back, and a module
    cannot be sent (unpickling ``brian2`` imports it in the client's communication thread,
    where Brian2's import fails).
    """
    from cx_bodysize import import_brian2

    import_brian2()
    _experiment.names()


def run_task(task: dict, out_dir: str, engine: str | None = None) -> dict:
    """Run one task into ``out_dir/runs/<key>/`` and return its row (on any worker).

    An exception is caught: the row says ``failed`` with the error, and the task's folder
    keeps ``traceback.txt``. A finished task of the same config and seed is kept; anything
    else in the folder (a damaged or missing file) is run again.
    """
    import importlib

    from cx_bodysize import import_brian2

    import_brian2()  # a worker runs tasks in a thread, where a plain first import fails
    from cx_bodysize.engine import compiled

    t0 = time.perf_counter()
    folder = Path(out_dir) / "runs" / task["key"]
    row = {"key": task["key"], "seed": task["seed"], **task["point"]}
    builds = compiled.builds_made()
    try:
        importlib.import_module(task["module"])  # registers experiments not found by entry points
        # force: the folder is this task's own, and a damaged summary.json there (which
        # run_and_write cannot tell from another experiment's) is rerun, not refused.
        result = _experiment.run_and_write(
            task["experiment"],
            task["config"],
            task["seed"],
            folder,
            engine=engine,
            resume=True,
            force=True,
        )
        row.update(status="done", error="", resumed=result.resumed, **_scalars(result.summary))
    except Exception as exc:  # recorded, and the sweep goes on
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(folder / "traceback.txt", traceback.format_exc())
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:500], resumed=False)
    row["builds"] = compiled.builds_made() - builds
    row["task_s"] = time.perf_counter() - t0
    return row


# -- the table ------------------------------------------------------------------------------------
def _table(rows: Iterable[dict], order: list[str]):
    import pandas as pd

    by_key = {r["key"]: r for r in rows}
    frame = pd.DataFrame([by_key[k] for k in order if k in by_key])
    return frame


def _write_table(out: Path, rows: dict, order: list[str]) -> None:
    frame = _table(rows.values(), order)
    buf = _io.BytesIO()
    frame.to_parquet(buf, index=False)
    atomic_write_bytes(out / "results.parquet", buf.getvalue())
    atomic_write_text(out / "results.csv", frame.to_csv(index=False))


def _read_table(out: Path) -> dict:
    import pandas as pd

    path = out / "results.parquet"
    if not path.exists():
        return {}
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # a damaged table: rebuild it from the runs rather than trust it
        warnings.warn(f"{path} cannot be read ({exc}); rerunning what it lacks", stacklevel=2)
        return {}
    return {r["key"]: r for r in frame.to_dict("records")}


# -- running ------------------------------------------------------------------------------------
def max_workers() -> int:
    """The most workers of an embedded LocalCluster: 4 x the cores (each a process with its
    own Brian2 and builds; the networks are single-threaded)."""
    return 4 * (os.cpu_count() or 1)


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per task (as ``results.parquet``).
    done, failed, kept : int
        Tasks finished in this call, failed, and kept from an earlier call (``resume``).
    builds : int
        Compiled builds the tasks made.
    wall_s : float, s
        Wall time of the call.
    out : pathlib.Path
        The sweep's folder.
    """

    table: Any
    done: int
    failed: int
    kept: int
    builds: int
    wall_s: float
    out: Path


def _check_folder(out: Path, spec: SweepSpec, resume: bool, force: bool = False) -> None:
    """ValueError unless ``out`` is new, empty, or this sweep's folder (with ``resume``)."""
    if not out.is_dir():
        return  # a new folder (a file there is refused by ensure_out_dir)
    saved = out / "sweep.toml"
    if not saved.exists():
        others = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
        if others and not force:
            raise ValueError(
                f"{str(out)!r} holds no sweep but {_what_is_there(out, others)}: choose a new or "
                "empty folder, or give --force (force=True) to write the sweep beside them"
            )
        return
    try:
        other = load_spec(saved)
    except ValueError:
        other = None
    if not resume:
        raise ValueError(
            f"{str(out)!r} holds a sweep already: give --resume (resume=True) to go on with it, "
            "or choose another output folder"
        )
    same = other is not None and (other.experiment, other.seeds, other.grid, other.base) == (
        spec.experiment,
        spec.seeds,
        spec.grid,
        spec.base,
    )  # tolerances only change the summary
    if not same:
        raise ValueError(
            f"{str(out)!r} holds a different sweep ({saved}); --resume goes on only with the same "
            "spec: choose another output folder"
        )


def _what_is_there(out: Path, names: list[str]) -> str:
    """A few words on a folder's files: the run it holds, or the first few names."""
    listed = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
    try:
        kind = json.loads((out / "summary.json").read_text(encoding="utf-8")).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None
    if isinstance(kind, str):
        return f"the results of a {kind!r} run ({listed})"
    return f"other files ({listed})"


def _check_task(folder: Path, exp: _experiment.Experiment) -> str:
    """Why a finished task's folder cannot be kept ('' if it can): its ``summary.json``
    must be valid, every table the experiment declares (and its summary counts) there, and
    every file the same as when ``summary.json`` recorded its sha256
    (:func:`cx_bodysize.experiment.check_files`)."""
    try:
        summary = read_json(folder / "summary.json", kind=exp.name)
        if exp.summary_type is not None:
            exp.summary_type.from_dict(summary)
    except (TypeError, ValueError) as exc:
        return f"its summary.json cannot be used ({exc})"
    rows = summary.get("rows")
    names = [*exp.tables, *(rows if isinstance(rows, Mapping) else ())]
    for name in dict.fromkeys(names):
        path = folder / f"{name}.csv"
        if not path.is_file():
            return f"{path} is missing"
    # Every file the run wrote, against the sha256 its summary.json records.
    return _experiment.check_files(folder, exp)


def _probe_scheduler(address: str, timeout_s: float = SCHEDULER_TIMEOUT_S) -> dict:
    """The identity of the Dask scheduler at ``address``, asked within ``timeout_s``.

    ``distributed.Client(address, timeout=...)`` bounds the TCP connection only: since
    distributed 2023.4 the comm handshake has no deadline (dask/distributed#7698), so a port
    that answers but is no Dask scheduler (a plain HTTP server) holds the client for ever.
    Here the connection, the handshake and an ``identity`` request run in a thread of their
    own under one deadline.

    Raises
    ------
    ValueError
        In one line: an unreachable address, a peer that does not answer as Dask does, or
        a Dask server that is no scheduler (a worker's address).
    """
    import asyncio
    import threading

    from distributed.comm import connect

    async def ask() -> dict:
        comm = await connect(address, timeout=max(timeout_s - 2.0, 1.0))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            await comm.close()

    out: dict = {}

    def target() -> None:
        try:
            out["info"] = asyncio.run(asyncio.wait_for(ask(), timeout_s))
        except BaseException as exc:  # reported in the caller's thread
            out["error"] = exc

    thread = threading.Thread(target=target, name="cx-bodysize-probe", daemon=True)
    thread.start()
    thread.join(timeout_s + 2.0)
    exc = out.get("error")
    what = f"the Dask scheduler at {address!r}"
    if "info" not in out and exc is None:  # pragma: no cover - the deadline above holds
        raise ValueError(f"{what} did not answer within {timeout_s:g} s")
    if isinstance(exc, OSError) and str(exc).startswith("Timed out trying to connect"):
        raise ValueError(f"cannot reach {what} within {timeout_s - 2.0:g} s: {exc}")
    if isinstance(exc, ValueError):  # a malformed address or an unknown scheme
        raise ValueError(f"--scheduler {address!r}: {exc}")
    if exc is not None:
        detail = "no answer" if isinstance(exc, TimeoutError) else f"{type(exc).__name__}: {exc}"
        raise ValueError(
            f"{address!r} accepts connections but is no Dask scheduler ({detail} within "
            f"{timeout_s:g} s); give the address `dask scheduler` prints, tcp://HOST:8786"
        )
    info = out["info"]
    kind = info.get("type") if isinstance(info, Mapping) else None
    if kind != "Scheduler":
        raise ValueError(
            f"{address!r} is a Dask {kind or 'server'}, not a scheduler; give the address "
            "`dask scheduler` prints, tcp://HOST:8786"
        )
    return info


@contextlib.contextmanager
def _client(client=None, scheduler: str | None = None, workers: int | None = None, say=print):
    """A Dask client: the one given, one connected to ``scheduler``, or an embedded LocalCluster."""
    if client is not None:
        yield client
        return
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(
                f"cannot reach the Dask scheduler at {scheduler!r} within "
                f"{SCHEDULER_TIMEOUT_S:g} s: {exc}"
            ) from None
        say(f"sweep: on the cluster at {scheduler}; dashboard {c.dashboard_link}")
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or os.cpu_count() or 1
    dashboard = ":0" if _has_bokeh() else None
    # A task whose worker dies is retried once (then it fails as KilledWorker).
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=dashboard,
            silence_logs=50,
        )
        c = Client(cluster)
    if dashboard:
        say(f"sweep: {n} local workers; dashboard {c.dashboard_link}")
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def run_sweep(
    spec: SweepSpec,
    client=None,
    *,
    out_dir: str | os.PathLike,
    scheduler: str | None = None,
    workers: int | None = None,
    engine: str | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = False,
    say=print,
) -> SweepResult:
    """Run every task of ``spec`` on Dask and write the sweep's folder.

    Parameters
    ----------
    spec : SweepSpec
    client : distributed.Client, optional
        Run on this client's cluster (it is left open); else ``scheduler`` or a LocalCluster.
    out_dir : path-like
        The sweep's folder.
    scheduler : str, optional
        A scheduler's address (``tcp://HOST:PORT``) to submit to. It must answer as a Dask
        scheduler within :data:`SCHEDULER_TIMEOUT_S` (6 s), before anything is written.
    workers : int, optional
        Workers of the embedded LocalCluster, in [1, 4 x the cores] (default: the cores).
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    resume : bool
        Go on with a sweep in ``out_dir`` of the same spec: run only the tasks missing or
        failed, and those whose folder lacks a valid ``summary.json`` or one of the
        experiment's tables (``say`` gets which file).
    force : bool
        Write the sweep into a folder that holds files of no sweep (they are left there).
    progress : bool
        Show a progress bar (done, failed, running, ETA).
    say : callable
        Gets the lines worth telling (the dashboard, the counts).

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        Before anything runs (and before anything is written), for a bad spec (see
        :func:`tasks_of`), a folder holding another sweep or files of no sweep (without
        ``force``), a number of workers out of range, or a scheduler that cannot be reached
        or is no Dask scheduler (within 15 s).
    """
    t0 = time.perf_counter()
    tasks = tasks_of(spec)
    if workers is not None:
        most = max_workers()
        if isinstance(workers, bool) or not isinstance(workers, int | np.integer):
            raise ValueError(f"workers must be an integer, got {workers!r}")
        if not 1 <= workers <= most:
            raise ValueError(f"workers must be >= 1 and <= {most} (4 x the cores), got {workers}")
    if str(out_dir) == "":
        ensure_out_dir(out_dir)  # its one line on an empty path
    out = Path(out_dir)
    _check_folder(out, spec, resume, force)
    if client is None and scheduler is not None:
        _probe_scheduler(scheduler)
    out = ensure_out_dir(out)
    exp = _experiment.get(spec.experiment)
    write_toml(
        out / "sweep.toml",
        spec.to_document(),
        header=f"cx-bodysize sweep {spec.experiment}: {len(tasks)} tasks; go on with --resume",
    )
    order = [t["key"] for t in tasks]
    rows = {k: r for k, r in _read_table(out).items() if k in set(order)} if resume else {}
    kept = set()
    by_key = {t["key"]: t for t in tasks}
    for k, r in rows.items():
        if r.get("status") != "done":
            continue
        why = _check_task(out / "runs" / k, exp)
        if not why:  # the same config and seed, and what the config names (a robot's body)
            task = by_key[k]
            why = _experiment._same_run(out / "runs" / k, exp, task["seed"], task["config"])[1]
        if why:
            say(f"sweep: task {k} is run again: {why}")
        else:
            kept.add(k)
    rows = {k: rows[k] for k in kept}
    todo = [t for t in tasks if t["key"] not in kept]
    done = failed = 0
    if todo:
        with _client(client, scheduler, workers, say) as c:
            done, failed = _submit(c, todo, out, rows, order, engine, progress)
    _write_table(out, rows, order)
    table = _table(rows.values(), order)
    summarise(spec, table, out)
    builds = int(np.nansum(table["builds"])) if "builds" in table else 0
    result = SweepResult(table, done, failed, len(kept), builds, time.perf_counter() - t0, out)
    say(
        f"sweep {spec.experiment}: {len(tasks)} tasks, {done} run, {len(kept)} kept from before, {failed} failed, "
        f"{builds} compiled builds, {result.wall_s:.0f} s -> {out}"
    )
    return result


def _submit(
    client, todo: list[dict], out: Path, rows: dict, order: list[str], engine, progress: bool
):
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    futures = {
        client.submit(run_task, t, str(out), engine, key=f"cx-{t['key']}", pure=False): t
        for t in todo
    }
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="sweep", unit="task")
    done = failed = 0
    try:
        for fut in as_completed(futures):
            task = futures[fut]
            try:
                row = fut.result()
            except FutureCancelledError:  # pragma: no cover - only on shutdown
                continue
            except Exception as exc:  # the worker died twice (KilledWorker), or could not run it
                row = {
                    "key": task["key"],
                    "seed": task["seed"],
                    **task["point"],
                    "status": "failed",
                    "error": f"{type(exc).__name__}: {exc}"[:500],
                    "resumed": False,
                    "builds": 0,
                }
            rows[task["key"]] = row
            if row["status"] == "done":
                done += 1
            else:
                failed += 1
            _write_table(out, rows, order)  # a crash loses at most the tasks that were running
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(
                    f"done {done} failed {failed} running {len(todo) - done - failed}"
                )
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        _write_table(out, rows, order)
        raise
    finally:
        if bar is not None:
            bar.close()
    return done, failed


# -- the summary --------------------------------------------------------------------------------
def summarise(spec: SweepSpec, table, out: Path) -> None:
    """Write ``summary.md`` (per config: median, quartiles, min and max of the experiment's
    key figures over the seeds, and the fraction within each tolerance) and the figures."""
    exp = _experiment.get(spec.experiment)
    keys = [k for k, _ in spec.grid]
    figures = [f for f in getattr(exp, "key_figures", ()) if f in table.columns]
    figures += [f for f in spec.tolerance if f in table.columns and f not in figures]
    ok = table[table["status"] == "done"] if "status" in table else table
    lines = [
        f"# Sweep of {spec.experiment}",
        "",
        f"{len(table)} tasks: {len(ok)} done, {len(table) - len(ok)} failed; seeds "
        f"{_seed_text(spec.seeds)}; grid {', '.join(f'{k} = {list(v)}' for k, v in spec.grid) or 'none'}"
        + (f"; base {spec.base}" if spec.base else "")
        + ".",
        "",
        f"Made by `cx-bodysize sweep --file {out / 'sweep.toml'} --out {out} --resume`; the table is "
        "`results.parquet` (and `results.csv`).",
        "",
    ]
    groups = list(ok.groupby(keys, sort=False)) if keys else [((), ok)]
    for name in figures:
        lines += [
            f"## {name}",
            "",
            "| "
            + " | ".join(
                [*keys, "runs", "median", "q1", "q3", "min", "max"]
                + ([f"within {spec.tolerance[name]:g}"] if name in spec.tolerance else [])
            )
            + " |",
            "|" + " --- |" * (len(keys) + 6 + (name in spec.tolerance)),
        ]
        for point, group in groups:
            point = point if isinstance(point, tuple) else (point,)
            v = np.asarray(group[name], dtype=float)
            v = v[np.isfinite(v)]
            stats = (
                [f"{x:.4g}" for x in (np.median(v), *np.percentile(v, [25, 75]), v.min(), v.max())]
                if v.size
                else ["-"] * 5
            )
            cells = [str(p) for p in point] + [str(v.size), *stats]
            if name in spec.tolerance:
                within = np.mean(
                    np.abs(np.asarray(group[name], dtype=float)) <= spec.tolerance[name]
                )
                cells.append(f"{within:.2f}")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", f"![{name}](figures/{name.replace('.', '_')}.png)", ""]
    if "failed" in set(table.get("status", [])):
        lines += ["## Failed tasks", "", "| key | error |", "| --- | --- |"]
        for r in table[table["status"] == "failed"].to_dict("records"):
            lines.append(f"| {r['key']} | {str(r.get('error', '')).replace('|', '/')} |")
        lines.append("")
    traces = _traces(ok, keys, out)
    if traces:
        lines += ["## V_th over trials", "", "![V_th](figures/v_th.png)", ""]
    atomic_write_text(out / "summary.md", "\n".join(lines))
    _figures(ok, keys, figures, traces, out)


def _seed_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}"
    return ", ".join(map(str, s))


def _traces(ok, keys: list[str], out: Path) -> dict:
    traces: dict = {}
    for r in ok.to_dict("records"):
        try:
            s = json.loads((out / "runs" / r["key"] / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        if isinstance(s.get("v_th_trace"), list) and s["v_th_trace"]:
            label = ", ".join(f"{k}={r[k]}" for k in keys) or "all"
            traces.setdefault(label, []).append([s.get("v_th_start", 0.0), *s["v_th_trace"]])
    return traces


def _figures(ok, keys: list[str], figures: list[str], traces: dict, out: Path) -> None:
    if ok.empty:
        return
    from cx_bodysize.plotting import new_figure, plot_distribution, plot_trace_band, save_figure

    folder = ensure_out_dir(out / "figures")
    labels = [", ".join(f"{k}={r[k]}" for k in keys) or "all" for r in ok.to_dict("records")]
    for name in figures:
        fig, ax = new_figure(figsize=(max(4.0, 1.2 * len(set(labels)) + 2), 3.5))
        plot_distribution(labels, np.asarray(ok[name], dtype=float), ax=ax)
        ax.set_ylabel(name)
        save_figure(fig, folder / f"{name.replace('.', '_')}.png")
    if traces:
        fig, ax = new_figure(figsize=(6, 3.8))
        plot_trace_band(traces, ax=ax)
        ax.set_xlabel("trial")
        ax.set_ylabel("V_th (mV)")
        save_figure(fig, folder / "v_th.png")


# -- the command ----------------------------------------------------------------------------------
def add_parser(sub) -> None:
    """The ``sweep`` command's options (called by :mod:`cx_bodysize.cli`)."""
    p = sub.add_parser(
        "sweep",
        help="run one experiment over many seeds and configs, on Dask",
        description="Run one experiment over seeds and a grid of config changes, on Dask "
        "(a local cluster by default), into DIR/runs, with DIR/results.parquet.",
    )
    p.add_argument("experiment", nargs="?", help="the experiment to sweep (or --file)")
    p.add_argument(
        "--file",
        type=Path,
        metavar="FILE",
        help="a sweep file (TOML): experiment, seeds, [base], [grid], [tolerance]",
    )
    p.add_argument(
        "--seeds", default=None, metavar="A-B", help="seeds: 0-19, or 0-4,7,9 (default 0)"
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a config field and its values; repeatable (the sweep runs the product)",
    )
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a config change for every task; repeatable",
    )
    p.add_argument(
        "--tolerance",
        action="append",
        default=[],
        metavar="FIGURE=TOL",
        help="summary.md gives the fraction of seeds with |FIGURE| <= TOL; repeatable",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="the sweep's folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="workers of the local cluster (default: the cores)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler to submit to, tcp://HOST:PORT",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with the sweep in DIR: only what is missing or failed",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write the sweep into a DIR that holds files of no sweep (they are left there)",
    )


def spec_from_args(args) -> SweepSpec:
    """The spec of a ``sweep`` command line (a ``--file``, with the options on top).

    Raises
    ------
    ValueError
        For a missing experiment, malformed seeds, grids, settings or tolerances.
    """
    if args.file is not None:
        spec = load_spec(args.file)
        if args.experiment and args.experiment != spec.experiment:
            raise ValueError(f"{args.file} sweeps {spec.experiment!r}, not {args.experiment!r}")
    elif not args.experiment:
        raise ValueError("sweep needs an experiment (cx-bodysize sweep catch ...) or --file")
    else:
        spec = SweepSpec(args.experiment, (0,))
    seeds = parse_seeds(args.seeds, "--seeds") if args.seeds is not None else spec.seeds
    grid = dict(spec.grid)
    given: dict[str, str] = {}
    for item in args.grid:
        key, values = parse_grid_item(item)
        if key in given:  # a file's grid is replaced by --grid; one command line says it once
            raise ValueError(
                f"--grid {key} is given twice ({given[key]} and {item}): give it once, with "
                "all its values"
            )
        given[key] = item
        grid[key] = values
    base = dict(spec.base)
    for item in args.settings:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"--set takes KEY=VALUE, got {item!r}")
        base[key.strip()] = _toml_value(raw.strip())
    tolerance = dict(spec.tolerance)
    for item in args.tolerance:
        key, sep, raw = item.partition("=")
        try:
            tolerance[key.strip()] = float(raw)
        except ValueError:
            raise ValueError(f"--tolerance takes FIGURE=NUMBER, got {item!r}") from None
        if not sep or not math.isfinite(tolerance[key.strip()]):
            raise ValueError(f"--tolerance takes FIGURE=NUMBER, got {item!r}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    return SweepSpec(spec.experiment, seeds, tuple(grid.items()), base, tolerance)


def command(args) -> int:
    """Run ``cx-bodysize sweep``; the exit status is 1 if any task failed."""
    spec = spec_from_args(args)
    result = run_sweep(
        spec,
        out_dir=args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        engine=args.engine,
        resume=args.resume,
        force=args.force,
        progress=sys.stderr.isatty() and os.environ.get("CX_BODYSIZE_QUIET") != "1",
    )
    if result.failed:
        print(
            f"cx-bodysize sweep: {result.failed} of {len(result.table)} tasks failed (see {args.out / 'summary.md'} "
            "and each failed run's traceback.txt); rerun with --resume to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


_MOVED = {
    "SweepConfig": "AccuracyConfig",
    "accuracy_grid": "accuracy_grid",
    "run_parallax_sweep": "run_parallax_sweep",
}


def __getattr__(name: str):
    """The PB accuracy sweep's old names, deprecated: they forward to :mod:`cx_bodysize.accuracy`."""
    if name in _MOVED:
        from cx_bodysize import accuracy

        warnings.warn(
            f"cx_bodysize.sweep.{name} is deprecated; use cx_bodysize.accuracy.{_MOVED[name]}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(accuracy, _MOVED[name])
    raise AttributeError(f"module 'cx_bodysize.sweep' has no attribute {name!r}")
