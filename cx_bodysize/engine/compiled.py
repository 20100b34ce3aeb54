"""The compiled runner: Brian2's ``cpp_standalone`` device, built once, cached, rerun.

The runtime spends most of a short run outside the arithmetic: about 25 ms preparing code
objects and some 20 us of Python per time step. A standalone build moves the whole run into
one compiled binary. Here, for any circuit that hands the engine a builder and a plain spec
(:mod:`cx_bodysize.engine.network`):

Build
    :meth:`CompiledRunner.get` generates and compiles the network in a child process
    (Brian2's device is global to a process; the caller's session keeps its own), into a
    folder of the cache, :func:`cache_dir`. A build takes about 10 s and happens once per
    machine for each network shape: the key is a digest of the builder's name and spec, the
    versions of Python, Brian2 and NumPy, the compiler, and the source of the builder's
    module and of every package module it imports (:func:`~cx_bodysize.engine.network.source_digest`).
    Builds are made in a temporary folder and renamed into place, under an exclusive file
    lock: two processes asking for the same build at once build it once, and a reader
    never sees half a build. The child dies with its parent.
Background builds
    :meth:`CompiledRunner.prefetch` builds a spec in a background thread (its child at a
    lower priority) while the caller goes on: a circuit asks for the sizes it will likely
    need next, so that on a new machine their builds overlap with the first runs instead of
    adding to them. A foreground request for a build in progress waits for it (the lock);
    a failed background build is retried, or reported, by the foreground when needed.
    ``CX_BODYSIZE_PREFETCH=0`` turns it off.
Run
    One run is one run of the binary, with the run's inputs given as Brian2 ``run_args``:
    files in a private temporary folder (``/dev/shm`` when it has room), whose results (the
    spike monitors) are read back and deleted. Builds of up to
    :data:`~cx_bodysize.engine.serve.SERVE_MAX_BATCH` estimates stay loaded: the binary
    runs as a fork server (:mod:`cx_bodysize.engine.serve`), so a run no longer pays the
    binary's start; where that is not possible, each run starts the binary.
The cache heals
    A build is used only if its manifest, binary, library and static arrays are all there
    with the sizes and the sha256 recorded at build time (the manifest holds its own sha256
    too). The sizes are checked whenever a run starts the binary or loads the library; the
    content is hashed when a build is first used in a process (about 2 MB, a few ms), and
    again only if a file has changed since, never on a run's own path. A damaged build is
    moved aside and rebuilt under its lock, saying in one line which file is damaged; a
    manifest without the hashes (an older version's) is a damaged build. A run whose binary
    says anything (Brian2's binaries report errors on stdout or stderr and may still exit
    0), exits non-zero, or leaves results of the wrong size, marks the build broken: it is
    rebuilt once, and if the rebuilt one fails too the error names the folder and how to
    clear the cache. A fatal signal in the library, loaded into the process, is said in
    one line and recorded by the library's own handler (:mod:`cx_bodysize.engine.crashes`);
    the next process rebuilds that build once, and refuses its library (runs go to a server)
    if the rebuilt one crashes too. Stale build folders of killed
    builders are removed; builds unused for :data:`MAX_AGE_DAYS` days, or beyond
    :data:`MAX_CACHE_MB` in all, are pruned after each new build (``cx-bodysize cache``).
Early stop
    A network whose builder names a ``stop_on`` monitor can end a single run in the time
    step that monitor's group first fires: a C++ function sets the binary's stop flag
    (``Network::_globally_stopped``).
What a build changes
    State variables are float32 (:data:`FLOAT`; spike times stay float64), and the state
    updaters compute in float32 too (:func:`cx_bodysize.engine.codegen.single_precision_generator`); the binary writes
    only the spike monitors at its end (:func:`~cx_bodysize.engine.codegen.write_only`); its run loop reads the CPU clock
    once, not at every step (:func:`~cx_bodysize.engine.codegen.read_clock_once`); thresholds use the blocked
    template in ``templates/threshold.cpp``. The last three leave every spike as it was; with
    float32 too, the winners and decisions on the accuracy grid were those of the float64
    runtime in every case (``tests/test_engines.py`` compares the engines).

``python -m cx_bodysize.engine.compiled build REQUEST DIR`` is the child's entry point.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import hashlib
import json
import logging
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cx_bodysize.engine import codegen, crashes, inprocess
from cx_bodysize.engine.buildtime import (
    drop_precompiled_header,
    one_shot_makefile,
    precompiled_header,
)
from cx_bodysize.engine.cache import (  # noqa: F401 - the cache's names, also compiled's
    _KIND,
    _MANIFEST,
    _RUN_PREFIX,
    _STATIC,
    _VERIFIED,
    MAX_AGE_DAYS,
    MAX_CACHE_MB,
    _builds,
    _clean_stale_run_folders,
    _factories,
    _files_of,
    _folder_size,
    _last_used,
    _locked,
    _manifest_digest,
    _problem,
    _read_manifest,
    _remove_crash_records,
    _run_folder,
    _run_roots,
    _sha256_file,
    _stale_build_folders,
    _write_manifest,
    cache_dir,
    cache_info,
    clear_cache,
    is_plain,
    prune_cache,
)
from cx_bodysize.engine.codegen import FLOAT
from cx_bodysize.engine.network import source_digest
from cx_bodysize.engine.serve import (
    OUTPUT_FILE,
    SERVE_MAX_BATCH,
    ServerPool,
    patch_main,
    serving_enabled,
)

__all__ = [
    "FLOAT",
    "MAX_AGE_DAYS",
    "MAX_CACHE_MB",
    "MAX_SERVED",
    "CompiledRunner",
    "cache_dir",
    "cache_info",
    "clear_cache",
    "prune_cache",
    "is_plain",
    "builds_made",
    "prefetch_enabled",
    "wait_for_prefetch",
]

_log = logging.getLogger(__name__)

#: At most this many builds keep servers loaded (the least recently used stops first).
MAX_SERVED = 8
_STOP_INPUT = codegen.STOP_INPUT
_TEMPLATE = codegen.TEMPLATE
_BUILDS = [0]  # builds made by this process


def builds_made() -> int:
    """How many compiled builds this process has made (for sweeps' reports)."""
    return _BUILDS[0]


# -- build keys ---------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _machine() -> dict:
    import brian2

    cxx = os.environ.get("CXX", "g++")
    try:
        compiler = subprocess.run(
            [cxx, "--version"], capture_output=True, text=True, timeout=30
        ).stdout
        compiler = compiler.splitlines()[0] if compiler else cxx
    except (OSError, subprocess.SubprocessError):
        compiler = cxx
    # Not sys.executable: `python` and `python3` of one environment build the same binary.
    return {
        "python": platform.python_version(),
        "brian2": brian2.__version__,
        "numpy": np.__version__,
        "machine": platform.machine(),
        "compiler": compiler,
        "float": FLOAT,
    }


@functools.lru_cache(maxsize=64)
def _sources(modules: tuple[str, ...]) -> str:
    return source_digest(list(modules), [Path(__file__), Path(codegen.__file__), _TEMPLATE])


def _key(builder: str, spec: dict) -> tuple[str, dict]:
    modules = tuple(sorted({builder.split(":")[0], *_factories(spec)}))
    env = {**_machine(), "source": _sources(modules)}
    text = json.dumps({"builder": builder, "spec": spec, "env": env}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24], env


class _BrokenBuild(Exception):
    """A run showed that its build folder is damaged."""


class _CrashedBuild(_BrokenBuild):
    """The build's library crashed a process (its crash record says so): the one line
    that says it."""


# -- the runner ---------------------------------------------------------------------------------
class CompiledRunner:
    """One compiled network: a builder's spec, built once per machine and run many times.

    Use :meth:`get`; :meth:`run` has the interface of
    :meth:`cx_bodysize.engine.runtime.RuntimeRunner.run` (without ``duration`` and
    ``reset``: every compiled run starts from the initial state).
    """

    _loaded: dict[str, CompiledRunner] = {}

    def __init__(self, key: str, builder: str, spec: dict, path: Path, manifest: dict) -> None:
        self.key, self.builder, self.spec = key, builder, spec
        self.path, self.manifest = Path(path), manifest
        self.batch = int(spec.get("batch", 1))
        self._pool: ServerPool | None = None
        self._library: inprocess.Library | bool | None = None  # False: not in the process

    def _server_pool(self) -> ServerPool | None:
        """The fork servers of this build (:mod:`cx_bodysize.engine.serve`), if it serves."""
        if not self.manifest.get("serves") or self.batch > SERVE_MAX_BATCH:
            return None
        binary = self.path / self.manifest["binary"]
        if self._pool is None or self._pool.binary != binary:
            if self._pool is not None:
                self._pool.close()
            # No parent-death signal: it fires when the *thread* that started the server
            # ends (a batch's pool thread); a server ends at the end of its input instead,
            # which closes when this process ends, however it ends.
            self._pool = ServerPool(binary, self.path, self._served_folder)
        _SERVED[self.key] = self
        _SERVED.move_to_end(self.key)  # most recently used last
        while len(_SERVED) > MAX_SERVED:  # the least recently used build stops serving
            _, oldest = _SERVED.popitem(last=False)
            oldest.close()
        return self._pool

    def close(self) -> None:
        """End this build's idle servers (they hold its binary open); the next run restarts one."""
        _SERVED.pop(self.key, None)
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    @classmethod
    def close_all(cls) -> None:
        """:meth:`close` every loaded build."""
        for runner in cls._loaded.values():
            runner.close()

    @property
    def serving(self) -> bool:
        """Whether runs go to a loaded server (False: one start of the binary a run, or no
        run has started a server yet)."""
        pool = self._pool
        return pool is not None and pool.failed is None and serving_enabled()

    def __repr__(self) -> str:
        return f"CompiledRunner({self.builder!r}, batch={self.batch}, path={str(self.path)!r})"

    @classmethod
    def get(cls, builder: str, spec: dict) -> CompiledRunner:
        """The build of ``builder`` for ``spec``: loaded, or built and cached.

        Raises
        ------
        ValueError
            If ``spec`` is not plain data.
        """
        if not is_plain(spec):
            raise ValueError(f"a compiled build needs a spec of plain data, got {spec!r}")
        key, env = _key(builder, spec)
        runner = cls._loaded.get(key)
        if runner is None:
            path, manifest = _ensure_built(key, {"builder": builder, "spec": spec, "env": env})
            with _LOADING:
                runner = cls._loaded.setdefault(key, cls(key, builder, spec, path, manifest))
        return runner

    @classmethod
    def cached(cls, builder: str, spec: dict) -> CompiledRunner | None:
        """The build of ``builder`` for ``spec`` if it is loaded or complete in the cache;
        None, without building anything, if it is not (yet)."""
        if not is_plain(spec):
            raise ValueError(f"a compiled build needs a spec of plain data, got {spec!r}")
        key, _ = _key(builder, spec)
        runner = cls._loaded.get(key)
        if runner is None:
            final = cache_dir() / key
            manifest = _usable(final)
            if manifest is None:
                return None
            _touch(final)
            with _LOADING:
                runner = cls._loaded.setdefault(key, cls(key, builder, spec, final, manifest))
        return runner

    @classmethod
    def building(cls, builder: str, spec: dict) -> bool:
        """Whether a background build of ``spec`` is under way in this process (started by
        :meth:`prefetch`, not finished, not failed)."""
        key, _ = _key(builder, spec)
        return key in _PREFETCHING and key not in _PREFETCH_FAILED

    @classmethod
    def prefetch(cls, builder: str, spec: dict) -> bool:
        """Build ``spec`` in the background if it is not built yet (see :func:`prefetch`)."""
        if not is_plain(spec) or not prefetch_enabled():
            return False
        key, env = _key(builder, spec)
        if key in cls._loaded or key in _PREFETCHING or key in _PREFETCH_FAILED:
            return False
        _PREFETCHING.add(key)
        request = {"builder": builder, "spec": spec, "env": env}
        thread = threading.Thread(
            target=_prefetch_one, args=(key, request), name=f"cx-prefetch-{key}", daemon=True
        )
        thread.start()
        _PREFETCH_THREADS.append(thread)
        return True

    @property
    def input_names(self) -> tuple[str, ...]:
        """The names of the per-run inputs (the engine's own stop flag left out)."""
        return tuple(n for n in self.manifest["inputs"] if n != _STOP_INPUT)

    def run(self, inputs: Mapping[str, Any] | None = None, *, stop_early: bool = False) -> dict:
        """One run of the binary with ``inputs`` (SI base units, by input name).

        Returns each monitor's (indices, times in ms). A damaged build is rebuilt once.

        Raises
        ------
        ValueError
            For an input the network does not take.
        RuntimeError
            If the build fails even after a rebuild (naming its folder), or no temporary
            folder has room for the run's files.
        """
        values = dict(inputs or {})
        unknown = sorted(set(values) - set(self.input_names))
        if unknown:
            raise ValueError(
                f"unknown run input {unknown[0]!r}; this network takes {list(self.input_names)}"
            )
        if _STOP_INPUT in self.manifest["inputs"]:
            values[_STOP_INPUT] = float(stop_early)
        for attempt in (0, 1):
            try:
                return self._run_once(values)
            except _BrokenBuild as exc:
                if attempt:
                    raise RuntimeError(
                        f"the compiled build in {self.path} fails even after a rebuild ({exc}); "
                        "remove it with `cx-bodysize cache clear` (or delete the folder) and report "
                        "the problem"
                    ) from None
                _notify(
                    str(exc)
                    if isinstance(exc, _CrashedBuild)
                    else f"compiled build {self.path} is damaged ({exc}): rebuilding it",
                    level=logging.WARNING,
                )
                self._library = None  # the rebuilt one is loaded at its first run
                self.path, self.manifest = _ensure_built(
                    self.key,
                    {"builder": self.builder, "spec": self.spec, "env": self.manifest["env"]},
                    broken_built_at=self.manifest.get("built_at"),
                    rebuild=True,
                )
        raise AssertionError("unreachable")  # pragma: no cover

    def _in_process(self) -> inprocess.Library | None:
        """This build loaded into the process (:mod:`cx_bodysize.engine.inprocess`), if it
        has a library and it loads; None otherwise (the runs go to a server)."""
        if self._library is None:
            self._library = False
            if self.manifest.get("library") and inprocess.in_process_enabled():
                problem = _problem(self.path, self.manifest)
                if problem is not None:
                    raise _BrokenBuild(problem)
                # A library that crashed a process is rebuilt once; refused if its rebuild
                # crashed too (cx_bodysize.engine.crashes).
                what = f"the build {self.key}"
                ident = crashes.build_id(self.manifest.get("built_at"))
                action, line = crashes.verdict(what, self.path, ident)
                if action == "rebuild":
                    raise _CrashedBuild(line)
                if action == "refuse":
                    _notify(f"{line}; its runs go to a server", level=logging.WARNING)
                    return None
                specs = self.manifest["inputs"]
                try:
                    self._library = inprocess.Library.load(
                        self.path / self.manifest["library"],
                        self.path,
                        [
                            (specs[n]["dtype"], specs[n]["size"])
                            for n in self.manifest["library_inputs"]
                        ],
                        [
                            self.manifest["outputs"][key][v]["dtype"]
                            for key, v in self.manifest["library_outputs"]
                        ],
                        crash=(what, ident),
                    )
                except OSError as exc:
                    _log.warning(
                        "cannot load %s in the process (%s): it runs in a server", self.path, exc
                    )
        return self._library or None

    def _run_in_process(self, library: inprocess.Library, arrays: dict) -> dict | None:
        try:
            outs = library.run([arrays[n] for n in self.manifest["library_inputs"]])
        except OSError as exc:
            _log.warning(
                "a run of %s in the process failed (%s): it runs in a server", self.path, exc
            )
            self._library = False
            return None
        got = dict(zip(map(tuple, self.manifest["library_outputs"]), outs, strict=True))
        return {
            key: (got[key, "i"].astype(int), got[key, "t"].astype(float) * 1e3)
            for key in self.manifest["outputs"]
        }

    def _run_once(self, values: dict) -> dict:
        arrays = {}
        for name, spec in self.manifest["inputs"].items():
            v = np.asarray(values.get(name, 0.0), dtype=spec.get("dtype", "float64"))
            if v.shape != (spec["size"],):
                v = np.broadcast_to(v, (spec["size"],))
            arrays[name] = np.ascontiguousarray(v)
        # In the process (its files were checked when it was loaded), else a server, else
        # a one-off run of the binary.
        if self.batch == 1 and inprocess.in_process_enabled():
            library = self._in_process()
            if library is not None:
                out = self._run_in_process(library, arrays)
                if out is not None:
                    return out
        pool = self._server_pool()
        # A loaded server read its files when it started; a new server or a one-off run
        # reads them now, so check them first.
        if pool is None or not pool.has_idle():
            problem = _problem(self.path, self.manifest)
            if problem is not None:
                raise _BrokenBuild(problem)
        _clean_stale_run_folders()
        if pool is not None:
            out = pool.run(lambda folder: self._write_inputs(folder, arrays), self._served_results)
            if out is not None:
                return out
        with _run_folder(self._need_bytes(arrays)) as tmp:
            args = self._write_inputs(tmp + os.sep, arrays)
            try:
                proc = subprocess.run(
                    [
                        str(self.path / self.manifest["binary"]),
                        "--results_dir",
                        tmp + os.sep,
                        *args,
                    ],
                    cwd=self.path,
                    capture_output=True,
                    text=True,
                )
            except OSError as exc:  # truncated, not executable, ...
                raise _BrokenBuild(f"the binary cannot be started: {exc}") from None
            # Brian2's binaries report problems (a missing static array, a bad argument) on
            # stdout or stderr, and may still exit with 0: any output is a failure.
            said = (proc.stdout + proc.stderr).strip()
            if proc.returncode != 0 or said:
                raise _BrokenBuild(f"exit code {proc.returncode}: {said[-1500:]}")
            return self._results(tmp + os.sep)

    def _need_bytes(self, arrays: dict) -> int:
        """Room a run's files need: its inputs and (a generous bound on) its spikes."""
        return sum(a.nbytes for a in arrays.values()) + 16 * self.batch * 128 + (64 << 10)

    def _served_folder(self) -> tempfile.TemporaryDirectory:
        """A served run folder: room for a run of this build (a server keeps it)."""
        full = {
            n: np.zeros(s["size"], dtype=s.get("dtype", "float64"))
            for n, s in self.manifest["inputs"].items()
        }
        return _run_folder(self._need_bytes(full))

    def _write_inputs(self, folder: str, arrays: dict) -> list[str]:
        """Write the array inputs into ``folder``; the run's ``name=value`` arguments."""
        args = []
        for name, spec in self.manifest["inputs"].items():
            v = arrays[name]
            if spec["size"] == 1:
                args.append(f"{spec['arg']}={float(v[0])!r}")
                continue
            fname = f"{folder}{name}.dat"
            data = v.tobytes()
            try:
                fd = os.open(fname, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                try:
                    written = os.write(fd, data)
                finally:
                    os.close(fd)
            except OSError as exc:
                raise RuntimeError(f"cannot write the run inputs to {folder}: {exc}") from None
            if written != len(data):
                raise RuntimeError(
                    f"cannot write the run inputs to {folder}: {written} of "
                    f"{len(data)} bytes written (is the folder full?)"
                )
            args.append(f"{spec['arg']}={fname}")
        return args

    def _served_results(self, folder: str, code: int) -> dict:
        said = ""
        with contextlib.suppress(OSError):
            with open(folder + OUTPUT_FILE, "rb") as f:
                said = f.read().decode(errors="replace").strip()
        if code != 0 or said:
            raise _BrokenBuild(f"exit code {code}: {said[-1500:]}")
        return self._results(folder)

    def _results(self, folder: str) -> dict:
        """Read the spike monitors a run wrote into ``folder`` (and remove their files)."""
        out = {}
        for key, files in self.manifest["outputs"].items():
            arrays = []
            for v in ("i", "t"):
                path = folder + files[v]["file"]
                dtype = np.dtype(files[v]["dtype"])
                try:
                    with open(path, "rb") as f:
                        data = f.read()
                except FileNotFoundError:
                    raise _BrokenBuild(f"the run wrote no {files[v]['file']}") from None
                os.unlink(path)  # a later run in this folder cannot read these results
                if len(data) % dtype.itemsize:
                    self._space_check(folder)
                    raise _BrokenBuild(
                        f"{files[v]['file']} has {len(data)} bytes, not a whole number of {dtype}"
                    )
                arrays.append(np.frombuffer(data, dtype=dtype))
            i, t = arrays
            if i.size != t.size:
                self._space_check(folder)
                raise _BrokenBuild(f"monitor {key!r} wrote {i.size} indices but {t.size} times")
            out[key] = (i.astype(int), t.astype(float) * 1e3)
        return out

    @staticmethod
    def _space_check(tmp: str) -> None:
        free = shutil.disk_usage(tmp).free
        if free < (1 << 20):
            raise RuntimeError(
                f"the run's results in {tmp} are incomplete: the folder is full "
                f"({free} bytes free); free some space (or set TMPDIR)"
            )


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """In a child process: be killed when the parent dies (Linux), so no orphan builds on."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _background_child() -> None:  # pragma: no cover - runs in the child
    """A background child (the warm-up): dies with its parent, yields the cores to the
    foreground."""
    _die_with_parent()
    with contextlib.suppress(OSError):
        os.nice(10)


def _background_build_child() -> None:  # pragma: no cover - runs in the child
    """A background build's child: dies with its parent, at the lowest priority, below the
    foreground and below the warm-up (whose compiles the next experiment waits for)."""
    _die_with_parent()
    with contextlib.suppress(OSError):
        os.nice(19)


def _notify(message: str, level: int = logging.INFO, logger: logging.Logger = _log) -> None:
    """Say what the user waits for (or a warning), wherever they look.

    One record of ``logger`` (INFO unless ``level``; under ``cx_bodysize``: a log file gets
    it), and the same line on stderr, which a terminal, a piped shell and Jupyter's output
    area all show. Not on stderr when a logging handler already writes the record there
    (``logging.basicConfig(level="INFO")``): said once; nor, below WARNING, when
    ``CX_BODYSIZE_QUIET=1``. A warning that no handler takes is not logged (Python's
    last-resort handler would print it a second time, bare).
    """
    if level < logging.WARNING or logger.hasHandlers():
        logger.log(level, message)
    quiet = os.environ.get("CX_BODYSIZE_QUIET", "") == "1" and level < logging.WARNING
    if quiet or _logged_to_stderr(level, logger):
        return
    print(f"cx_bodysize: {message}", file=sys.stderr, flush=True)


def _logged_to_stderr(level: int, logger: logging.Logger = _log) -> bool:
    """Whether a record of ``level`` from ``logger`` reaches a handler that writes to
    ``sys.stderr``."""
    if not logger.isEnabledFor(level):
        return False
    at: logging.Logger | None = logger
    while at is not None:
        for h in at.handlers:
            if (
                type(h) is logging.StreamHandler
                and getattr(h, "stream", None) is sys.stderr
                and h.level <= level
            ):
                return True
        at = at.parent if at.propagate else None
    return False


#: The durations of this machine's last foreground builds (s), in the cache.
_BUILD_TIMES = "build_times.json"
_BUILD_TIMES_KEPT = 20
#: What a first build takes when this machine has made none yet: 11 s in the benchmark
#: (``first_build_s`` of benchmarks/results/bench.json), 38 s on a user's new machine
#: (issue 31), 48 s into an empty cache on this 2-core machine under load.
_FIRST_BUILD_TEXT = "usually 10 to 60 s"


def _usual_build_text(root: Path) -> str:
    """How long a build usually takes here: the median of this machine's last builds."""
    try:
        times = [float(t) for t in json.loads((root / _BUILD_TIMES).read_text())]
    except (OSError, ValueError, TypeError):
        times = []
    times = [t for t in times if np.isfinite(t) and t > 0]
    if not times:
        return _FIRST_BUILD_TEXT
    usual = float(np.median(times))
    usual_s = f"{usual:.0f}" if usual >= 10 else f"{usual:.1f}"
    return f"usually about {usual_s} s here (median of {len(times)} earlier builds)"


def _record_build_time(root: Path, seconds: float) -> None:
    """Add a build's duration to the machine's record (best effort: a lost record only
    makes the next notice's estimate older)."""
    path = root / _BUILD_TIMES
    with contextlib.suppress(OSError, ValueError, TypeError):
        try:
            times = list(json.loads(path.read_text()))
        except (OSError, ValueError):
            times = []
        times = [*times, round(float(seconds), 1)][-_BUILD_TIMES_KEPT:]
        tmp = path.with_name(f"{_BUILD_TIMES}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(times))
        os.replace(tmp, path)


def _ensure_built(
    key: str,
    request: dict,
    broken_built_at: float | None = None,
    rebuild: bool = False,
    background: bool = False,
) -> tuple[Path, dict]:
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    final = root / key
    manifest = final / _MANIFEST

    if not rebuild:
        m = _usable(final)
        if m is not None:
            _touch(final)
            return final, m
    with _locked(root / f"{key}.lock"):
        m, problem = _inspect(final)
        # Built by another process while we waited; or, asked to rebuild a broken build,
        # already rebuilt by another process (a newer build than the broken one).
        if m is not None and (not rebuild or m.get("built_at") != broken_built_at):
            _touch(final)
            return final, m
        for stale in _stale_build_folders(root, key):  # left by a killed builder
            shutil.rmtree(stale, ignore_errors=True)
        again = rebuild
        if final.exists():  # damaged, incomplete or old: not a build
            again = True
            if problem is not None and not rebuild:  # (a rebuild's caller has said why)
                _notify(
                    f"compiled build {final} is damaged ({problem}): moving it aside and "
                    "rebuilding it",
                    level=logging.WARNING,
                )
            _discard(final, problem)
        work = Path(tempfile.mkdtemp(prefix=f"{key}.build-", dir=root))
        try:
            (work / "request.json").write_text(json.dumps(request))
            what = f"the compiled network {request['builder']} (batch {request['spec'].get('batch', 1)})"
            if not background:
                _notify(
                    f"{'rebuilding' if again else 'building'} {what} once for this machine "
                    f"({_usual_build_text(root)}); the first run of a new network shape waits "
                    "for it ..."
                )
            t0 = time.perf_counter()
            proc = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "cx_bodysize.engine.compiled",
                    "build",
                    str(work / "request.json"),
                    str(work),
                ],
                capture_output=True,
                text=True,
                preexec_fn=(_background_build_child if background else _die_with_parent)
                if os.name == "posix"
                else None,
                # A background build compiles one file at a time: it takes what the
                # foreground leaves of one core, not every core (make's -j).
                env=dict(os.environ, **({_BUILD_JOBS: "1"} if background else {})),
            )
            if proc.returncode != 0 or not (work / _MANIFEST).is_file():
                raise RuntimeError(
                    f"compiled build failed (exit code {proc.returncode}); its last output:\n"
                    f"{(proc.stdout + proc.stderr)[-3000:]}"
                )
            seconds = time.perf_counter() - t0
            if background:
                _log.info("built %s in the background in %.1f s", what, seconds)
            else:
                _notify(f"built {what} in {seconds:.1f} s, kept in {root} for later runs")
                _record_build_time(root, seconds)
            os.rename(work, final)
            _BUILDS[0] += 1
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
    _touch(final)
    with contextlib.suppress(OSError):
        prune_cache()
    return final, _read_manifest(manifest)


def _inspect(final: Path) -> tuple[dict | None, str | None]:
    """(its manifest, None) if the build folder ``final`` is a complete, usable build;
    (None, why not) if it is damaged, incomplete or old; (None, None) if there is none."""
    manifest = final / _MANIFEST
    if not final.exists():
        return None, None
    if not manifest.is_file():
        return None, f"{_MANIFEST} is missing"
    try:
        m = _read_manifest(manifest)
    except ValueError as exc:
        return None, str(exc)
    problem = _problem(final, m)
    return (m, None) if problem is None else (None, problem)


def _usable(final: Path) -> dict | None:
    """The manifest of the build folder ``final`` if it is a complete, usable build."""
    return _inspect(final)[0]


def _discard(final: Path, problem: str | None) -> None:
    """Move a damaged build folder out of the way (a stale build folder: never used, and
    removed by the next build of its key if it cannot be removed now), then remove it."""
    aside = Path(tempfile.mkdtemp(prefix=f"{final.name}.build-damaged-", dir=final.parent))
    try:
        os.rename(final, aside)  # onto the empty folder
    except OSError as exc:
        shutil.rmtree(aside, ignore_errors=True)
        raise RuntimeError(
            f"compiled build {final} is damaged ({problem or 'it fails'}) and cannot be moved "
            f"aside ({exc.strerror or exc}); delete that folder"
        ) from None
    shutil.rmtree(aside, ignore_errors=True)


_SERVED: collections.OrderedDict[str, CompiledRunner] = collections.OrderedDict()
#: The environment variable giving a build child make's number of parallel jobs.
_BUILD_JOBS = "CX_BODYSIZE_BUILD_JOBS"
_PREFETCHING: set[str] = set()
#: Keys whose background build failed in this process (the foreground then builds them
#: itself, and reports the failure).
_PREFETCH_FAILED: set[str] = set()
_LOADING = threading.Lock()
_PREFETCH_THREADS: list[threading.Thread] = []


def prefetch_enabled() -> bool:
    """False when ``$CX_BODYSIZE_PREFETCH`` is ``0``."""
    return os.environ.get("CX_BODYSIZE_PREFETCH", "1").strip() != "0"


def _prefetch_one(key: str, request: dict) -> None:
    """A background build: at low priority, quietly; a failure is left to the foreground
    (which builds again, or reports it, when the build is needed)."""
    try:
        _ensure_built(key, request, background=True)
    except Exception as exc:  # noqa: BLE001 - the foreground's own build will say it
        _log.info("background build of %s failed: %s", request["builder"], exc)
        _PREFETCH_FAILED.add(key)
    finally:
        _PREFETCHING.discard(key)


def wait_for_prefetch(timeout: float | None = None) -> None:
    """Wait for this process's background builds (tests, benchmarks)."""
    for thread in list(_PREFETCH_THREADS):
        thread.join(timeout)


_TOUCHED: set[Path] = set()


def _touch(build: Path) -> None:
    """Mark a build used now (once per process), for pruning."""
    if build in _TOUCHED:
        return
    _TOUCHED.add(build)
    with contextlib.suppress(OSError):
        (build / "last_used").touch()


# -- the child process ------------------------------------------------------------------------
def _build(request_path: str, directory: str) -> None:  # pragma: no cover - runs in the child
    import brian2 as b2

    from cx_bodysize.engine.network import load_builder

    request = json.loads(Path(request_path).read_text())
    b2.set_device("cpp_standalone", directory=directory, build_on_run=False)
    b2.prefs.devices.cpp_standalone.openmp_threads = 0
    jobs = os.environ.get(_BUILD_JOBS, "").strip()
    if jobs.isdigit() and int(jobs) > 0:  # make's parallel jobs (not the binary: not in the key)
        b2.prefs.devices.cpp_standalone.extra_make_args_unix = [f"-j{int(jobs)}"]
    # Single-precision state: the step is bound by memory traffic, and float32 made it 1.35x
    # faster with the same decisions as the float64 runtime (docs/performance.md).
    b2.prefs.core.default_float_dtype = np.dtype(FLOAT).type
    library = int(request["spec"].get("batch", 1)) == 1
    if library:  # objects that link into cx_lib.so too (cx_bodysize.engine.inprocess)
        b2.prefs.codegen.cpp.extra_compile_args_gcc = [
            *b2.prefs.codegen.cpp.extra_compile_args_gcc,
            "-fPIC",
            "-fvisibility=hidden",
        ]
    built = load_builder(request["builder"])(request["spec"], codegen.code_object_class())
    inputs = {}
    for name, (group, var) in built.inputs.items():
        variable = group.variables[var]
        inputs[name] = {
            "arg": f"{group.name}.{var}",
            "size": 1 if variable.scalar else int(variable.size),
            "dtype": np.dtype(variable.dtype).name,
            "array": b2.device.get_array_name(variable),
        }
    if built.stop_on is not None:
        source = built.monitors[built.stop_on].source
        stopper = b2.NeuronGroup(
            1, "stop_enabled : 1 (shared)\nhit : 1", clock=source.clock, name="engine_stopper"
        )
        syn = b2.Synapses(
            source,
            stopper,
            on_pre="hit_post = cx_stop_run(stop_enabled_post)",
            namespace={"cx_stop_run": codegen.stop_function()},
            clock=source.clock,
            name="engine_stop_synapses",
        )
        syn.connect(j="0")
        built.network.add(stopper, syn)
        inputs[_STOP_INPUT] = {
            "arg": "engine_stopper.stop_enabled",
            "size": 1,
            "dtype": np.dtype(stopper.variables["stop_enabled"].dtype).name,
            "array": b2.device.get_array_name(stopper.variables["stop_enabled"]),
        }
    built.network.run(built.duration, namespace={})  # names come from the groups' own namespaces
    b2.device.build(directory=directory, compile=False, run=False, with_output=False)
    serves = patch_main(Path(directory) / "main.cpp")
    monitors = built.monitors
    keep = [
        b2.device.get_array_name(m.variables[v], access_data=False)
        for m in monitors.values()
        for v in ("i", "t")
    ]
    patched = codegen.write_only(Path(directory) / "objects.cpp", keep)
    clock_once = codegen.read_clock_once(Path(directory) / "network.cpp")
    lib_inputs = list(inputs)
    if library:
        library = inprocess.write_source(
            Path(directory),
            [inputs[name]["array"] for name in lib_inputs],
            keep,
        )
    if library:
        with open(Path(directory) / "makefile", "a") as f:
            f.write(inprocess.link_rule())
    pch = precompiled_header(Path(directory))
    one_shot = one_shot_makefile(Path(directory))
    b2.device.compile_source(directory, "gcc", debug=False, clean=False)
    if library:
        proc = subprocess.run(
            ["make", inprocess.LIBRARY], cwd=directory, capture_output=True, text=True
        )
        library = proc.returncode == 0 and (Path(directory) / inprocess.LIBRARY).is_file()
    drop_precompiled_header(Path(directory))
    outputs = {
        key: {
            v: {
                "file": b2.device.get_array_filename(m.variables[v]),
                "dtype": np.dtype(m.variables[v].dtype).name,
            }
            for v in ("i", "t")
        }
        for key, m in monitors.items()
    }
    manifest = {
        "kind": _KIND,
        "builder": request["builder"],
        "spec": request["spec"],
        "env": request["env"],
        "binary": "main",
        "inputs": inputs,
        "outputs": outputs,
        "writes_only_monitors": patched,
        "reads_cpu_clock_once": clock_once,
        # In the process (cx_bodysize.engine.inprocess): the inputs in the library's order,
        # and its outputs, (monitor, "i" or "t") in the order of `keep`.
        "library": inprocess.LIBRARY if library else None,
        "library_inputs": lib_inputs,
        "library_outputs": [[key, v] for key in monitors for v in ("i", "t")],
        "serves": serves,
        "precompiled_header": pch,
        "one_shot_makefile": one_shot,
        "built_at": time.time(),
    }
    _write_manifest(Path(directory), manifest)  # with the files' sizes and sha256


if __name__ == "__main__":  # pragma: no cover - run in a child process
    if len(sys.argv) != 4 or sys.argv[1] != "build":
        sys.exit("usage: python -m cx_bodysize.engine.compiled build REQUEST DIR")
    _build(sys.argv[2], sys.argv[3])
