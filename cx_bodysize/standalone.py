"""Compiled PB networks: Brian2's ``cpp_standalone`` device, built once, cached, rerun.

The runtime spends most of a short run outside the arithmetic: about 25 ms preparing code
objects and some 20 us of Python per time step. A standalone build moves the whole run
into one compiled binary. Here:

Build
    :meth:`PBProject.get` generates and compiles the network for one batch size in a child
    process (Brian2's device is global to a process; the caller's session keeps its own),
    into a folder of the cache, :func:`cache_dir`. A build takes 10-20 s and happens once
    per machine for each network shape: the key is a digest of the parameters, the batch
    size, the versions of Python, Brian2 and NumPy, the compiler, and the source of the
    modules that generate the network. Builds are made in a temporary folder and renamed
    into place, under an exclusive file lock: two processes asking for the same build at
    once build it once, and a reader never sees half a build.
Run
    One run is one call of the binary, with the run's inputs (the afferent gains of layer 1,
    the decision neuron's V_th) given as Brian2 ``run_args``: files in a private temporary
    folder, whose results (the spike monitors) are read back and deleted. Concurrent runs of
    one build do not share any file they write.
Batches
    Batches are split into chunks of the built :data:`SIZES` (:func:`plan_chunks`) and run
    two at a time (:func:`parallel_map`), one process per core.
Early stop
    A single decision can end in the time step its decision neuron first fires: a C++
    function sets the binary's stop flag (``Network::_globally_stopped``).
What a build changes
    State variables are float32 (:data:`FLOAT`; spike times stay float64); the binary
    writes only the spike monitors at its end (:func:`_write_only`); thresholds use the
    blocked template in ``standalone_templates/threshold.cpp``. The last two leave every
    spike as it was; with float32 too, the winners and decisions on the accuracy grid were
    those of the float64 runtime in every case (``tests/test_engines.py`` compares the
    engines; ``docs/performance.md`` has the measured effect of each change).

``python -m cx_bodysize.standalone build SPEC DIR`` is the child process's entry point.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import hashlib
import json
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

__all__ = [
    "SIZES",
    "available",
    "missing_tools",
    "supports",
    "cache_dir",
    "clear_cache",
    "plan_chunks",
    "chunk_cost",
    "parallel_map",
    "PBProject",
]

_log = logging.getLogger(__name__)

#: Batch sizes with a compiled build. A batch is run in chunks of these sizes; 4096
#: estimates of the 90-neuron network are about 740,000 neurons and 80 MB in one process.
SIZES = (1, 16, 256, 4096)
#: The floating-point type of compiled builds' state variables.
FLOAT = "float32"
_MANIFEST = "manifest.json"
_KIND = "standalone_build"
#: Source files whose text is part of the build key: a change to them rebuilds.
_SOURCES = ("pb.py", "output.py", "neurons.py", "standalone.py", "standalone_templates/threshold.cpp")


# -- what this machine can do -------------------------------------------------------------
def missing_tools() -> list[str]:
    """The tools a standalone build needs that are not on PATH (empty: none missing)."""
    missing = []
    if shutil.which(os.environ.get("CXX", "g++")) is None and shutil.which("c++") is None:
        missing.append("a C++ compiler (g++ or c++)")
    if shutil.which("make") is None:
        missing.append("make")
    return missing


@functools.lru_cache(maxsize=1)
def available() -> bool:
    """Whether standalone builds can be made here (a C++ compiler and make on PATH)."""
    return not missing_tools()


def supports(readout) -> bool:
    """Whether a PB readout has a compiled form (none, or the decision neuron)."""
    from cx_bodysize.output import DecisionNeuron

    return readout is None or type(readout) is DecisionNeuron


def cache_dir() -> Path:
    """Where builds are kept: ``$CX_BODYSIZE_CACHE_DIR``, else ``$XDG_CACHE_HOME/cx_bodysize``
    (default ``~/.cache/cx_bodysize``), with a ``standalone`` folder inside."""
    root = os.environ.get("CX_BODYSIZE_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(xdg, "cx_bodysize")
    return Path(root) / "standalone"


def clear_cache() -> int:
    """Delete every build in :func:`cache_dir` (they are rebuilt on use); returns how many.

    Builds for older versions of the code are never used again but stay until cleared.
    """
    root = cache_dir()
    if not root.is_dir():
        return 0
    # Finished builds only (a build in progress is a "<key>.build-*" folder that its
    # builder renames or removes itself), each under its key's lock.
    builds = [e for e in root.iterdir() if e.is_dir() and "." not in e.name]
    for build in builds:
        with _locked(root / f"{build.name}.lock"):
            shutil.rmtree(build, ignore_errors=True)
    return len(builds)


# -- chunks -------------------------------------------------------------------------------
#: Fixed cost of one run of a binary (start, load, write results), in estimates' worth of
#: simulation: about 3.5 ms against about 0.1 ms an estimate (docs/performance.md).
RUN_OVERHEAD_ESTIMATES = 32


def chunk_cost(plan: list[int]) -> int:
    """The cost of a plan of chunk sizes, in estimates: simulated plus fixed overheads."""
    return sum(plan) + RUN_OVERHEAD_ESTIMATES * len(plan)


def plan_chunks(total: int, sizes: tuple[int, ...] = SIZES) -> list[int]:
    """Chunk sizes (each in ``sizes``) covering ``total`` estimates at the least cost.

    The cost is :func:`chunk_cost`: every chunk simulates all its estimates (the last one
    is padded) and pays a fixed overhead per run. Largest chunks first.

    >>> plan_chunks(240)
    [256]
    >>> plan_chunks(40)
    [16, 16, 16]
    """
    if isinstance(total, bool) or not isinstance(total, int | np.integer) or total < 1:
        raise ValueError(f"total must be a positive integer, got total={total!r}")
    return list(_plan(int(total), tuple(sorted(int(s) for s in sizes))))


@functools.lru_cache(maxsize=1024)
def _plan(total: int, sizes: tuple[int, ...]) -> tuple[int, ...]:
    """:func:`plan_chunks` for validated arguments (``sizes`` ascending), remembered."""
    largest = sizes[-1]
    # Whole chunks of the largest size, then the cheapest cover of the remainder (which may
    # itself be one more largest chunk).
    full, rest = divmod(int(total), largest)
    best: list[list[int]] = [[]]  # best[r]: cheapest cover of r estimates
    for r in range(1, rest + 1):
        options = [[s] + best[max(r - s, 0)] for s in sizes]
        best.append(min(options, key=chunk_cost))
    return tuple([largest] * full + sorted(best[rest], reverse=True))


def parallel_map(fn, items: list, workers: int | None = None) -> list:
    """``[fn(x) for x in items]``, with up to ``workers`` (default: the cores) at a time.

    For functions that wait on a child process, so threads suffice.
    """
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(items) < 2:
        return [fn(x) for x in items]
    with concurrent.futures.ThreadPoolExecutor(max_workers=min(workers, len(items))) as pool:
        return list(pool.map(fn, items))


# -- build keys and the cache -------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _environment() -> dict:
    import brian2

    here = Path(__file__).parent
    source = hashlib.sha256()
    for name in _SOURCES:
        source.update((here / name).read_bytes())
    cxx = os.environ.get("CXX", "g++")
    try:
        compiler = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30).stdout
        compiler = compiler.splitlines()[0] if compiler else cxx
    except (OSError, subprocess.SubprocessError):
        compiler = cxx
    return {
        "python": sys.version.split()[0],
        "executable": sys.executable,
        "brian2": brian2.__version__,
        "numpy": np.__version__,
        "machine": platform.machine(),
        "compiler": compiler,
        "source": source.hexdigest(),
    }


def _spec(params, batch: int, readout) -> dict:
    return {
        "pb_params": asdict(params),
        "readout": None if readout is None else {"kind": "decision", "params": asdict(readout.params)},
        "batch": int(batch),
        "float": FLOAT,
    }


def _key(spec: dict) -> str:
    text = json.dumps({"spec": spec, "env": _environment()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive advisory lock on ``path`` (created if missing), held for the block."""
    import fcntl

    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _tmp_root() -> str | None:
    """A memory-backed folder for run files where there is one (``/dev/shm``)."""
    shm = "/dev/shm"
    return shm if os.path.isdir(shm) and os.access(shm, os.W_OK) else None


class PBProject:
    """One compiled PB network (a batch size, with or without its decision neuron).

    Use :meth:`get`; :meth:`run` has the interface of the runtime network in
    :mod:`cx_bodysize.pb`.
    """

    _loaded: dict[str, PBProject] = {}

    def __init__(self, path: Path, manifest: dict, params, readout=None) -> None:
        self.path = Path(path)
        self.readout = readout
        self.gains = params.gains
        self.manifest = manifest
        self.batch = int(manifest["spec"]["batch"])
        self.binary = self.path / manifest["binary"]

    def __repr__(self) -> str:
        return f"PBProject(batch={self.batch}, path={str(self.path)!r})"

    @classmethod
    def get(cls, params, batch: int, readout=None) -> PBProject:
        """The build for these parameters and batch size: loaded, or built and cached."""
        if not supports(readout):
            raise ValueError(f"readout {readout!r} has no compiled form")
        spec = _spec(params, batch, readout)
        key = _key(spec)
        project = cls._loaded.get(key)
        if project is None:
            project = cls(*_ensure_built(key, spec), params, readout)
            cls._loaded[key] = project
        return project

    def run(self, alphas: np.ndarray, betas: np.ndarray, readout_inputs: dict | None = None,
            stop_early: bool = False):
        """Run one window for ``batch`` estimates.

        ``alphas`` and ``betas`` are arrays of shape (batch,) in rad, already validated;
        ``readout_inputs`` are the readout's (``v_th`` in mV). Returns the spikes of layer 1,
        layer 2 and the readout, as the runtime network does. ``stop_early`` (batch 1 with a
        readout) ends the run in the step in which the readout neuron fires.
        """
        from cx_bodysize.pb import afferent_gains

        if not self.binary.is_file():  # the cache was cleared under us: build again
            self.path, self.manifest = _ensure_built(self.path.name, self.manifest["spec"])
            self.binary = self.path / self.manifest["binary"]
        values = dict(zip(("g_inh", "g_exc"), afferent_gains(self.gains, alphas, betas), strict=True))
        if self.readout is not None:
            values.update(self.readout.inputs(**(readout_inputs or {})))
            if "stop_enabled" in self.manifest["inputs"]:
                values["stop_enabled"] = float(stop_early)
        with tempfile.TemporaryDirectory(prefix="cx_run_", dir=_tmp_root()) as tmp:
            args = []
            for name, spec in self.manifest["inputs"].items():
                dtype = np.dtype(spec.get("dtype", "float64"))
                v = np.ascontiguousarray(np.broadcast_to(np.asarray(values[name], dtype=dtype),
                                                         (spec["size"],)))
                if spec["size"] == 1:
                    args.append(f"{spec['arg']}={float(v[0])!r}")
                else:
                    fname = os.path.join(tmp, f"{name}.dat")
                    v.tofile(fname)
                    args.append(f"{spec['arg']}={fname}")
            proc = subprocess.run(
                [str(self.binary), "--results_dir", tmp + os.sep, *args],
                cwd=self.path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            )
            # The binary reports bad inputs on stderr and may still exit with 0.
            if proc.returncode != 0 or proc.stderr.strip():
                raise RuntimeError(
                    f"standalone run of {self.path} failed (exit code {proc.returncode}): "
                    f"{proc.stderr.strip()[-2000:]}"
                )
            out = {}
            for key, files in self.manifest["outputs"].items():
                i, t = (np.fromfile(os.path.join(tmp, files[v]["file"]), dtype=files[v]["dtype"])
                        for v in ("i", "t"))
                out[key] = (i.astype(int), t.astype(float) * 1e3)
        return out


def _ensure_built(key: str, spec: dict) -> tuple[Path, dict]:
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    final = root / key
    manifest = final / _MANIFEST
    if manifest.is_file():
        return final, _read_manifest(manifest)
    with _locked(root / f"{key}.lock"):
        if manifest.is_file():  # built by another process while we waited
            return final, _read_manifest(manifest)
        if final.exists():  # a folder without a manifest is not a build
            shutil.rmtree(final)
        work = Path(tempfile.mkdtemp(prefix=f"{key}.build-", dir=root))
        try:
            (work / "spec.json").write_text(json.dumps(spec))
            _log.info("building the compiled PB network for batch %d in %s (once per machine)",
                      spec["batch"], final)
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-m", "cx_bodysize.standalone", "build", str(work / "spec.json"), str(work)],
                capture_output=True, text=True,
            )
            if proc.returncode != 0 or not (work / _MANIFEST).is_file():
                raise RuntimeError(
                    f"standalone build failed (exit code {proc.returncode}); its last output:\n"
                    f"{(proc.stdout + proc.stderr)[-3000:]}"
                )
            _log.info("built standalone PB network (batch %d) in %.1f s", spec["batch"],
                      time.perf_counter() - t0)
            os.rename(work, final)
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
    return final, _read_manifest(manifest)


def _read_manifest(path: Path) -> dict:
    from cx_bodysize.io import read_json

    return read_json(path, kind=_KIND)


# -- the child process --------------------------------------------------------------------
def _stop_function():
    """``cx_stop_run(spiked)``: in a compiled run, end the run once ``spiked`` is 1."""
    import brian2 as b2

    f = b2.Function(lambda spiked: 0.0 * spiked, arg_units=[1], return_unit=b2.volt / b2.second)
    f.implementations.add_implementation(
        "cpp",
        """
        double cx_stop_run(double spiked)
        {
            if (spiked > 0.5)
                Network::_globally_stopped = true;
            return 0.0;
        }
        """,
        compiler_kwds={"headers": ['"network.h"']},
        name="cx_stop_run",
    )
    return f


def _code_object_class():
    """Brian2's standalone code objects, with the threshold template of this package.

    Brian2's thresholder tests every neuron in a loop with a store, which the compiler does
    not vectorise; with some 740,000 neurons a step it took 40% of a batched run. The
    template in ``standalone_templates/threshold.cpp`` finds the same spikes in blocks.
    It is a copy of Brian2 2.9's; other Brian2 versions use their own (None).
    """
    import brian2
    from brian2.devices.cpp_standalone.codeobject import CPPStandaloneCodeObject

    if not brian2.__version__.startswith("2.9."):
        return None

    class BlockedThresholdCodeObject(CPPStandaloneCodeObject):
        templater = CPPStandaloneCodeObject.templater.derive(
            "cx_bodysize", templates_dir="standalone_templates"
        )

    return BlockedThresholdCodeObject


def _build(spec_path: str, directory: str) -> None:
    import brian2 as b2

    from cx_bodysize.io import write_json
    from cx_bodysize.neurons import IzhikevichParams
    from cx_bodysize.output import DecisionNeuron, DecisionParams
    from cx_bodysize.pb import ParallaxParams, _Objects

    spec = json.loads(Path(spec_path).read_text())
    d = spec["pb_params"]
    params = ParallaxParams(**{**d, "neuron": IzhikevichParams(**d["neuron"])})
    readout = None
    if spec["readout"] is not None:
        r = spec["readout"]["params"]
        readout = DecisionNeuron(DecisionParams(**{**r, "neuron": IzhikevichParams(**r["neuron"])}))
    b2.set_device("cpp_standalone", directory=directory, build_on_run=False)
    b2.prefs.devices.cpp_standalone.openmp_threads = 0
    # Single-precision state: the step is bound by memory traffic, and float32 made it 1.35x
    # faster with the same decisions as the float64 runtime (docs/performance.md).
    b2.prefs.core.default_float_dtype = np.dtype(spec["float"]).type
    objs = _Objects(params, spec["batch"], _code_object_class(), readout)
    monitors = {"pb_spikes2": objs.m2}
    if objs.m1 is not None:
        monitors["pb_spikes1"] = objs.m1
    if readout is not None:
        monitors["readout"] = objs.readout_state.monitor
        if spec["batch"] == 1:
            group = objs.readout_state.group
            # Before the threshold test of the step, v >= v_peak is the spike condition; the
            # function returns 0 (it only stops), so I_D is unchanged.
            group.namespace["cx_stop_run"] = _stop_function()
            op = group.run_regularly("I_D = I_D + cx_stop_run(int(v >= v_peak)*stop_enabled)",
                                     when="thresholds", order=-1, name="decision_stop")
            objs.net.add(op)
    inputs = {}
    a = np.full(spec["batch"], 0.5)
    rin = {"v_th": 0.0} if readout is not None else None
    keys = list(objs.inputs(a, a + 0.1, rin))
    if readout is not None and spec["batch"] == 1:
        keys.append((objs.readout_state.group, "stop_enabled"))
    for group, name in keys:
        var = group.variables[name]
        inputs[name] = {"arg": f"{group.name}.{name}", "size": 1 if var.scalar else int(var.size),
                        "dtype": np.dtype(var.dtype).name}
    objs.net.run(objs.duration)
    b2.device.build(directory=directory, compile=False, run=False, with_output=False)
    keep = [b2.device.get_array_name(m.variables[v], access_data=False)
            for m in monitors.values() for v in ("i", "t")]
    patched = _write_only(Path(directory) / "objects.cpp", keep)
    b2.device.compile_source(directory, "gcc", debug=False, clean=False)
    outputs = {
        key: {v: {"file": b2.device.get_array_filename(m.variables[v]),
                  "dtype": np.dtype(m.variables[v].dtype).name} for v in ("i", "t")}
        for key, m in monitors.items()
    }
    write_json(Path(directory) / _MANIFEST, {
        "spec": spec, "env": _environment(), "binary": "main", "inputs": inputs, "outputs": outputs,
        "writes_only_monitors": patched,
    }, kind=_KIND)


def _write_only(objects_cpp: Path, keep: list[str]) -> bool:
    """Make the binary write only the arrays in ``keep`` (and its run info) at its end.

    Brian2's generated ``_write_arrays()`` writes every array of the network (some 100
    files, 30 MB for 1024 estimates); a run needs only the spike monitors. Returns False,
    leaving the file as it is, if the function does not have the expected shape.
    """
    import re

    text = objects_cpp.read_text()
    start = text.find("void _write_arrays()")
    brace = text.find("{", start)
    if start < 0 or brace < 0:
        return False
    depth = 0
    for end in range(brace, len(text)):
        depth += {"{": 1, "}": -1}.get(text[end], 0)
        if depth == 0:
            break
    else:
        return False
    body = text[brace + 1:end]
    blocks = re.split(r"\n(?=[ \t]*ofstream outfile_)", body)
    kept = [blocks[0]]
    for block in blocks[1:]:
        name = re.match(r"\s*ofstream outfile_(\w+);", block)
        if name is None:
            return False
        if name.group(1) in keep or name.group(1) in ("last_run_info", "profiling_info"):
            kept.append(block)
    if sum(1 for b in kept[1:] if re.match(r"\s*ofstream outfile_(\w+);", b).group(1) in keep) != len(keep):
        return False
    objects_cpp.write_text(text[:brace + 1] + "\n".join(kept) + text[end:])
    return True


if __name__ == "__main__":  # pragma: no cover - run in a child process
    if len(sys.argv) != 4 or sys.argv[1] != "build":
        sys.exit("usage: python -m cx_bodysize.standalone build SPEC DIR")
    _build(sys.argv[2], sys.argv[3])
