"""The compiled runner: Brian2's ``cpp_standalone`` device, built once, cached, rerun.

The runtime spends most of a short run outside the arithmetic: about 25 ms preparing code
objects and some 20 us of Python per time step. A standalone build moves the whole run into
one compiled binary. Here, for any circuit that hands the engine a builder and a plain spec
(:mod:`cx_bodysize.engine.network`):

Build
    :meth:`CompiledRunner.get` gives the build of a builder's spec: loaded, or built and
    cached. :mod:`cx_bodysize.engine.build` makes it, once per machine for each network
    shape, in a child process (Brian2's device is global to a process; the caller's
    session keeps its own), into a folder of the cache, :func:`cache_dir`, under a key
    that digests the spec, the machine and the engine's sources, and under an exclusive
    file lock: two processes asking for the same build at once build it once, and a
    reader never sees half a build. What a build changes in Brian2's code is said there.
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

The build machinery's names (``_ensure_built``, ``_key``, :func:`builds_made`, ...) are
also importable from here, as the cache's are.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cx_bodysize.engine import build, codegen, crashes, inprocess
from cx_bodysize.engine.build import (  # noqa: F401 - the build's names, also compiled's
    _BUILD_JOBS,
    _BUILD_TIMES,
    _BUILD_TIMES_KEPT,
    _BUILDS,
    _FIRST_BUILD_TEXT,
    _PREFETCH_FAILED,
    _PREFETCH_THREADS,
    _PREFETCHING,
    _TEMPLATE,
    _TOUCHED,
    _background_build_child,
    _background_child,
    _build,
    _die_with_parent,
    _discard,
    _ensure_built,
    _inspect,
    _key,
    _logged_to_stderr,
    _machine,
    _notify,
    _prefetch_one,
    _record_build_time,
    _sources,
    _touch,
    _usable,
    _usual_build_text,
    builds_made,
    prefetch_enabled,
    wait_for_prefetch,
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
from cx_bodysize.engine.serve import (
    OUTPUT_FILE,
    SERVE_MAX_BATCH,
    ServerPool,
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
        self._spares: list[inprocess.Library] = []  # more loaded copies, for runs at once
        self._spare_lock = threading.Lock()
        self._no_spares = False  # a copy could not be loaded: one at a time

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
        return key in build._PREFETCHING and key not in build._PREFETCH_FAILED

    @classmethod
    def prefetch(cls, builder: str, spec: dict) -> bool:
        """Build ``spec`` in the background if it is not built yet (see :func:`prefetch`)."""
        if not is_plain(spec) or not prefetch_enabled():
            return False
        key, env = _key(builder, spec)
        if key in cls._loaded or key in build._PREFETCHING or key in build._PREFETCH_FAILED:
            return False
        build._PREFETCHING.add(key)
        request = {"builder": builder, "spec": spec, "env": env}
        thread = threading.Thread(
            target=build._prefetch_one, args=(key, request), name=f"cx-prefetch-{key}", daemon=True
        )
        thread.start()
        build._PREFETCH_THREADS.append(thread)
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
        has a library and it loads; None otherwise (the runs go to a server). Loaded once:
        the chunks of a batch that start at once wait for it."""
        if self._library is None:
            with self._spare_lock:
                return self._load_library()
        return self._library or None

    def _load_library(self) -> inprocess.Library | None:
        """:meth:`_in_process`'s first load (with ``_spare_lock`` held)."""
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

    def _idle_copy(self, first: inprocess.Library) -> inprocess.Library:
        """A loaded copy of this build's library that no other thread is running: ``first``
        or a spare, else a new copy (:func:`~cx_bodysize.engine.inprocess.copy_of`) up to
        one per core (the chunks a batch runs at once, ``batching.parallel_map``), else
        ``first`` (its runs wait for one another: each copy's runs are serialised)."""
        for library in (first, *self._spares):
            if not library.busy:
                return library
        with self._spare_lock:
            for library in self._spares:
                if not library.busy:
                    return library
            if self._no_spares or 1 + len(self._spares) >= (os.cpu_count() or 1):
                return first
            try:
                spare = inprocess.Library.load(
                    inprocess.copy_of(first.path, len(self._spares) + 1),
                    self.path,
                    first.inputs,
                    first.outputs,
                    crash=first.crash,
                )
            except OSError as exc:
                _log.warning(
                    "cannot load a second copy of %s (%s): one run at a time", self.path, exc
                )
                self._no_spares = True
                return first
            self._spares.append(spare)
            return spare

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
        if inprocess.in_process_enabled():
            library = self._in_process()
            if library is not None:
                out = self._run_in_process(self._idle_copy(library), arrays)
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


_SERVED: collections.OrderedDict[str, CompiledRunner] = collections.OrderedDict()
_LOADING = threading.Lock()
