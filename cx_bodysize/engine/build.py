"""The compiled engine's builds: their keys, making one in a child process, checking it.

The compiled runner (:class:`~cx_bodysize.engine.compiled.CompiledRunner`) asks this module
for the build of a builder's plain spec (:mod:`cx_bodysize.engine.network`); the cache
that keeps the builds is :mod:`cx_bodysize.engine.cache`.

Build
    A build is generated and compiled in a child process (Brian2's device is global to a
    process; the caller's session keeps its own), into a folder of the cache,
    :func:`~cx_bodysize.engine.cache.cache_dir`. A build takes about 10 s and happens once
    per machine for each network shape: the key (``_key``) is a digest of the builder's
    name and spec, the versions of Python, Brian2 and NumPy, the CPU's features (the
    builds are compiled with ``-march=native``), the compiler, and the source
    of the builder's module and of every package module it imports
    (:func:`~cx_bodysize.engine.network.source_digest`), of this module, of the runner's
    (:mod:`cx_bodysize.engine.compiled`) and of :mod:`cx_bodysize.engine.codegen`.
    Builds are made in a temporary folder and renamed into place, under an exclusive file
    lock: two processes asking for the same build at once build it once, and a reader
    never sees half a build. The child dies with its parent. A foreground build says so
    in one line, with how long this machine's last builds took (their median, kept in the
    cache); :func:`builds_made` counts this process's builds.
Damaged builds
    A build folder is used only if it is complete and its files pass the cache's checks
    (``_inspect``); a damaged one is moved aside and rebuilt under its lock, saying in one
    line which file is damaged.
Background builds
    :meth:`~cx_bodysize.engine.compiled.CompiledRunner.prefetch` builds a spec in a
    background thread (``_prefetch_one``), its child at the lowest priority and one
    compile at a time; a failed background build is left to the foreground.
    :func:`wait_for_prefetch` waits for them; ``CX_BODYSIZE_PREFETCH=0`` turns them off
    (:func:`prefetch_enabled`).
What a build changes
    State variables are float32 (:data:`~cx_bodysize.engine.codegen.FLOAT`; spike times
    stay float64), and the state updaters compute in float32 too
    (:func:`cx_bodysize.engine.codegen.single_precision_generator`); the binary writes
    only the spike monitors at its end (:func:`~cx_bodysize.engine.codegen.write_only`);
    its run loop reads the CPU clock once, not at every step
    (:func:`~cx_bodysize.engine.codegen.read_clock_once`); thresholds use the blocked
    template in ``templates/threshold.cpp``. The last three leave every spike as it was;
    with float32 too, the winners and decisions on the accuracy grid were those of the
    float64 runtime in every case (``tests/test_engines.py`` compares the engines).

``python -m cx_bodysize.engine.build build [--install FINAL] REQUEST DIR`` is the child's
entry point (``--install``: a background build's, which moves the finished build into place
itself, under the key's lock that it holds through the descriptor its parent passed on).
"""

from __future__ import annotations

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
from pathlib import Path

import numpy as np

from cx_bodysize.engine import codegen, inprocess, objcache
from cx_bodysize.engine.buildtime import (
    drop_precompiled_header,
    one_shot_makefile,
    precompiled_header,
)
from cx_bodysize.engine.cache import (
    _KIND,
    _MANIFEST,
    _factories,
    _locked,
    _problem,
    _read_manifest,
    _stale_build_folders,
    _write_manifest,
    cache_dir,
    prune_cache,
)
from cx_bodysize.engine.codegen import FLOAT
from cx_bodysize.engine.network import source_digest
from cx_bodysize.engine.serve import patch_main

__all__ = ["builds_made", "prefetch_enabled", "wait_for_prefetch"]

# The compiled engine's logger, as before builds had a module of their own: a user's logging
# configuration that names it still gets the build notices.
_log = logging.getLogger("cx_bodysize.engine.compiled")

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
        # The CPU's features: Brian2 compiles with -march=native, so a build made on one
        # CPU need not run on another (a home folder shared by a cluster's machines).
        "cpu": objcache.cpu_features(),
        "compiler": compiler,
        "float": FLOAT,
    }


@functools.lru_cache(maxsize=64)
def _sources(modules: tuple[str, ...]) -> str:
    # This module and the runner's (one module before): a change to either builds anew.
    runner = Path(__file__).with_name("compiled.py")
    return source_digest(list(modules), [Path(__file__), runner, Path(codegen.__file__), _TEMPLATE])


def _key(builder: str, spec: dict) -> tuple[str, dict]:
    modules = tuple(sorted({builder.split(":")[0], *_factories(spec)}))
    env = {**_machine(), "source": _sources(modules)}
    text = json.dumps({"builder": builder, "spec": spec, "env": env}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24], env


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
    """A background build's child: at the lowest priority, below the foreground and below
    the warm-up (whose compiles the next experiment waits for). It outlives its parent: a
    process that ends before its background build does (a ``reproduce`` worker) leaves the
    build to finish and install itself for the next run, instead of killing it half made
    every time. It stays in the parent's process group, so Ctrl-C stops it too."""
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
    with _locked(root / f"{key}.lock") as lock:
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
            command = [sys.executable, "-m", "cx_bodysize.engine.build", "build"]
            folders = [str(work / "request.json"), str(work)]
            if background:
                # The child installs the build itself (``--install FINAL``), holding this
                # key's lock through the descriptor it is given, and writes its output to
                # an unnamed file, not to pipes that end with this process.
                with tempfile.TemporaryFile("w+") as log:
                    proc = subprocess.run(
                        [*command, "--install", str(final), *folders],
                        stdin=subprocess.DEVNULL,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        pass_fds=(lock.fileno(),),
                        preexec_fn=_background_build_child if os.name == "posix" else None,
                        # It compiles one file at a time: it takes what the foreground
                        # leaves of one core, not every core (make's -j).
                        env=dict(os.environ, **{_BUILD_JOBS: "1"}),
                    )
                    log.seek(0)
                    output = log.read()
                made = proc.returncode == 0 and (final / _MANIFEST).is_file()
            else:
                proc = subprocess.run(
                    [*command, *folders],
                    capture_output=True,
                    text=True,
                    preexec_fn=_die_with_parent if os.name == "posix" else None,
                )
                output = proc.stdout + proc.stderr
                made = proc.returncode == 0 and (work / _MANIFEST).is_file()
            if not made:
                raise RuntimeError(
                    f"compiled build failed (exit code {proc.returncode}); its last output:\n"
                    f"{output[-3000:]}"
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


#: The environment variable giving a build child make's number of parallel jobs.
_BUILD_JOBS = "CX_BODYSIZE_BUILD_JOBS"
_PREFETCHING: set[str] = set()
#: Keys whose background build failed in this process (the foreground then builds them
#: itself, and reports the failure).
_PREFETCH_FAILED: set[str] = set()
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
    # Every build's objects link into cx_lib.so too (cx_bodysize.engine.inprocess): a
    # single case's, and a chunk's, whose copies run a batch's chunks side by side.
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
    # The objects an earlier build compiled from the same text (cx_bodysize.engine.objcache).
    missing = None
    if objcache.enabled():
        missing = objcache.prefill(Path(directory), objcache.toolchain(request["env"]))
    b2.device.compile_source(directory, "gcc", debug=False, clean=False)
    if library:
        proc = subprocess.run(
            ["make", inprocess.LIBRARY], cwd=directory, capture_output=True, text=True
        )
        library = proc.returncode == 0 and (Path(directory) / inprocess.LIBRARY).is_file()
    objcache.store(Path(directory), missing)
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
        "objects_compiled": None if missing is None else len(missing),
        "built_at": time.time(),
    }
    _write_manifest(Path(directory), manifest)  # with the files' sizes and sha256


if __name__ == "__main__":  # pragma: no cover - run in a child process
    args = sys.argv[1:]
    usage = "usage: python -m cx_bodysize.engine.build build [--install FINAL] REQUEST DIR"
    install = None
    if args[:1] == ["build"] and args[1:2] == ["--install"] and len(args) == 5:
        install, args = args[2], ["build", *args[3:]]
    if len(args) != 3 or args[0] != "build":
        sys.exit(usage)
    try:
        _build(args[1], args[2])
    except BaseException:
        if install is not None:  # nobody may be left to clear it (the next build would)
            shutil.rmtree(args[2], ignore_errors=True)
        raise
    if install is not None:  # under the key's lock (its descriptor, passed on) until we exit
        os.rename(args[2], install)
