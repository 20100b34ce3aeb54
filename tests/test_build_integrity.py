"""Issue 32, item 1: content integrity for builds.

Every file of a compiled build that a run reads (the binary, ``cx_lib.so``, the static
arrays) and the robot's stepper library has its sha256 in its build's manifest, written at
build time, and checked when the build is first used in a process, before it is executed
or loaded. A damaged file of the same size used to give a silent wrong result (a zeroed
static array), a SIGBUS (a truncated ``cx_lib.so``) or a SIGSEGV (a byte-flipped
stepper). Here each fault is planted in a copy of a cache, and a fresh process must heal
it: say in one line which file is damaged, rebuild, and give the results of the undamaged
build, exit 0.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cx_bodysize.engine import cache, compiled, select
from robot_bridge import stepper

ROOT = Path(__file__).resolve().parents[1]
needs_compiler = pytest.mark.skipif(
    not select.compiler_available(), reason="no C++ compiler or make"
)
#: A catch run of a few seconds once its network is built: one compiled build (batch 1,
#: with its library) and the stepper.
CATCH = ["catch", "--balls", "1", "--max-trials", "4", "--test-step-m", "0.05", "--no-figures"]
#: Summary fields that differ from run to run (durations, and the hash of the summary).
_TIMES = ("wall_s", "learn_wall_s")


def _cli(cache: Path, out: Path, engine: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, CX_BODYSIZE_CACHE_DIR=str(cache), CX_BODYSIZE_PREFETCH="0")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("CX_BODYSIZE_QUIET", None)
    return subprocess.run(
        [sys.executable, "-m", "cx_bodysize.cli", "--engine", engine, *CATCH, "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=900,
        check=False,
    )


def _results(out: Path) -> dict:
    """What a run computed: its tables and model, and its summary without the durations."""
    summary = json.loads((out / "summary.json").read_text())
    for key in _TIMES:
        summary.pop(key)
    summary["sha256"].pop("summary.json")
    return {
        "summary": summary,
        "trials.csv": (out / "trials.csv").read_text(),
        "model.json": (out / "model.json").read_text(),
    }


def _damage_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "damaged" in line]


def _healed(proc: subprocess.CompletedProcess, reference: dict, out: Path, names: str) -> None:
    assert proc.returncode == 0, proc.stderr[-3000:]
    (line,) = _damage_lines(proc.stderr)  # one line, naming the file
    assert re.search(rf"\b{re.escape(names)}\b", line), line
    assert _results(out) == reference


def _write(path: Path, data: bytes) -> None:
    """Replace the file at ``path`` (a new file: one this process has loaded stays as it
    was in memory, as in another process)."""
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    tmp.chmod(path.stat().st_mode)
    os.replace(tmp, path)


def _zero_chunk(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[: len(data) // 2] = bytes(len(data) // 2)
    _write(path, bytes(data))


def _flip(path: Path, at: float = 0.5, count: int = 4096) -> None:
    data = bytearray(path.read_bytes())
    start = int(len(data) * at)
    for i in range(start, min(start + count, len(data))):
        data[i] ^= 0xFF
    _write(path, bytes(data))


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    _write(path, data[: len(data) // 2])


# -- a fresh process heals a damaged cache ---------------------------------------------------
@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A cache with the catch run's compiled build and stepper, and that run's results."""
    base = tmp_path_factory.mktemp("built")
    proc = _cli(base / "cache", base / "out", "standalone")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not _damage_lines(proc.stderr)
    (build,) = [p for p in (base / "cache" / "standalone").iterdir() if p.is_dir()]
    return base / "cache", build.name, _results(base / "out")


def _copy(cache: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "cache"
    shutil.copytree(cache, copy, symlinks=True)
    return copy


@pytest.mark.slow
@needs_compiler
def test_a_static_array_zeroed_at_the_same_size_is_rebuilt_not_believed(built, tmp_path):
    cache, key, reference = built
    cache = _copy(cache, tmp_path)
    arrays = cache / "standalone" / key / "static_arrays"
    target = max(arrays.iterdir(), key=lambda f: f.stat().st_size)
    size = target.stat().st_size
    _zero_chunk(target)
    assert target.stat().st_size == size
    _healed(_cli(cache, tmp_path / "out", "standalone"), reference, tmp_path / "out", target.name)


@pytest.mark.slow
@needs_compiler
def test_a_truncated_library_is_rebuilt_not_a_bus_error(built, tmp_path):
    cache, key, reference = built
    cache = _copy(cache, tmp_path)
    _truncate(cache / "standalone" / key / "cx_lib.so")
    _healed(_cli(cache, tmp_path / "out", "standalone"), reference, tmp_path / "out", "cx_lib.so")


@pytest.mark.slow
@needs_compiler
def test_a_byte_flipped_binary_is_rebuilt(built, tmp_path, monkeypatch):
    cache, key, reference = built
    cache = _copy(cache, tmp_path)
    _flip(cache / "standalone" / key / "main")
    monkeypatch.setenv("CX_BODYSIZE_IN_PROCESS", "0")  # the runs go to the binary
    _healed(_cli(cache, tmp_path / "out", "standalone"), reference, tmp_path / "out", "main")


@pytest.fixture(scope="module")
def stepped(tmp_path_factory):
    """A cache with only the stepper (the numpy engine builds no network), and its run."""
    base = tmp_path_factory.mktemp("stepped")
    proc = _cli(base / "cache", base / "out", "numpy")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return base / "cache", _results(base / "out")


@needs_compiler
def test_a_byte_flipped_stepper_is_rebuilt_not_a_crash(stepped, tmp_path):
    cache, reference = stepped
    cache = _copy(cache, tmp_path)
    (library,) = (cache / "stepper").rglob("*.so")
    size = library.stat().st_size
    _flip(library)
    assert library.stat().st_size == size
    _healed(_cli(cache, tmp_path / "out", "numpy"), reference, tmp_path / "out", "stepper")


# -- the checks themselves, on fake builds (no compiler needed) ------------------------------
REQUEST = {"builder": "cx_bodysize.pb:build_network", "spec": {"batch": 1}, "env": {}}


def _fake_build(folder: Path) -> Path:
    """A build folder as a build child leaves it: binary, library, static arrays, manifest."""
    folder.mkdir(parents=True)
    (folder / "main").write_bytes(b"#!/bin/sh\n" + bytes(range(256)) * 8)
    (folder / "main").chmod(0o755)
    (folder / "cx_lib.so").write_bytes(b"\x7fELF" + bytes(range(256)) * 4)
    (folder / "static_arrays").mkdir()
    (folder / "static_arrays" / "_static_array_w").write_bytes(_pattern(64))
    (folder / "objects.cpp").write_text("// a source: not read once the build is compiled\n")
    compiled._write_manifest(folder, {"kind": compiled._KIND, "binary": "main", "built_at": 1.0})
    return folder


def _pattern(n: int) -> bytes:
    return bytes((7 * i + 3) % 256 for i in range(n))


def _manifest(folder: Path) -> dict:
    return compiled._read_manifest(folder / compiled._MANIFEST)


@pytest.fixture
def fake_child(tmp_path, monkeypatch):
    """A cache of its own, and a build child that makes a fake build at once."""
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("CX_BODYSIZE_QUIET", raising=False)
    monkeypatch.setattr(cache, "_VERIFIED", {})
    calls = []

    def run(args, **kwargs):
        calls.append(args)
        work = Path(args[-1])
        shutil.rmtree(work)
        _fake_build(work)
        return subprocess.CompletedProcess(args, 0, "", "")

    monkeypatch.setattr(compiled.subprocess, "run", run)
    return calls


def test_the_manifest_records_the_sha256_of_every_file_a_run_reads(tmp_path):
    build = _fake_build(tmp_path / "b")
    m = _manifest(build)
    assert (
        set(m["sha256"])
        == set(m["files"])
        == {"main", "cx_lib.so", "static_arrays/_static_array_w"}
    )
    for rel, digest in m["sha256"].items():
        assert digest == hashlib.sha256((build / rel).read_bytes()).hexdigest()
        assert m["files"][rel] == (build / rel).stat().st_size
    assert compiled._problem(build, m) is None


@pytest.mark.parametrize(
    "rel",
    ["static_arrays/_static_array_w", "cx_lib.so", "main"],
    ids=["array", "library", "binary"],
)
def test_a_file_damaged_at_the_same_size_is_named(tmp_path, rel, monkeypatch):
    monkeypatch.setattr(cache, "_VERIFIED", {})
    build = _fake_build(tmp_path / "b")
    _zero_chunk(build / rel)
    problem = compiled._problem(build, _manifest(build))
    assert problem == f"{rel}: its sha256 is not the one recorded at build time"


def test_a_manifest_edited_at_the_same_size_is_damaged(tmp_path):
    build = _fake_build(tmp_path / "b")
    path = build / compiled._MANIFEST
    path.write_text(path.read_text().replace('"built_at": 1.0', '"built_at": 2.0'))
    with pytest.raises(ValueError, match="is damaged"):
        compiled._read_manifest(path)


def test_a_manifest_without_hashes_is_an_old_build(tmp_path):
    build = _fake_build(tmp_path / "b")
    m = _manifest(build)
    del m["sha256"], m["manifest_sha256"]
    (build / compiled._MANIFEST).write_text(json.dumps(m))
    assert compiled._inspect(build) == (
        None,
        "the manifest, of an older version, records no sha256 of its files",
    )


def test_the_content_is_hashed_once_a_process_and_again_after_a_change(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "_VERIFIED", {})
    build = _fake_build(tmp_path / "b")
    m = _manifest(build)
    hashed = []
    real = cache._sha256_file
    monkeypatch.setattr(cache, "_sha256_file", lambda p: hashed.append(p) or real(p))
    for _ in range(5):
        assert compiled._problem(build, m) is None
    assert len(hashed) == 3  # each file once
    _zero_chunk(build / "static_arrays" / "_static_array_w")  # after it was checked
    assert "static_arrays/_static_array_w" in compiled._problem(build, m)


def test_a_damaged_build_is_moved_aside_and_rebuilt_saying_which_file(fake_child, capsys):
    compiled._ensure_built("k1", REQUEST)
    capsys.readouterr()
    build = compiled.cache_dir() / "k1"
    _zero_chunk(build / "static_arrays" / "_static_array_w")
    cache._VERIFIED.clear()  # a new process
    path, manifest = compiled._ensure_built("k1", REQUEST)
    assert len(fake_child) == 2 and compiled._problem(path, manifest) is None
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (
        f"cx_bodysize: compiled build {build} is damaged (static_arrays/_static_array_w: its "
        "sha256 is not the one recorded at build time): moving it aside and rebuilding it"
    )
    assert err[1].startswith("cx_bodysize: rebuilding the compiled network")
    assert [p.name for p in compiled.cache_dir().iterdir() if p.is_dir()] == ["k1"]


def test_a_build_of_an_older_version_is_rebuilt(fake_child, capsys):
    compiled._ensure_built("k1", REQUEST)
    build = compiled.cache_dir() / "k1"
    m = _manifest(build)
    del m["sha256"], m["manifest_sha256"]
    (build / compiled._MANIFEST).write_text(json.dumps(m))
    capsys.readouterr()
    compiled._ensure_built("k1", REQUEST)
    assert len(fake_child) == 2
    assert (
        "(the manifest, of an older version, records no sha256 of its files): moving it aside"
        in capsys.readouterr().err
    )


def test_a_damaged_build_that_cannot_be_moved_aside_is_one_clear_error(fake_child, monkeypatch):
    compiled._ensure_built("k1", REQUEST)
    build = compiled.cache_dir() / "k1"
    _zero_chunk(build / "main")
    cache._VERIFIED.clear()

    def refuse(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(compiled.os, "rename", refuse)
    with pytest.raises(
        RuntimeError,
        match=rf"^compiled build {re.escape(str(build))} is damaged \(main: .*cannot be moved aside \(Permission denied\); delete that folder$",
    ):
        compiled._ensure_built("k1", REQUEST)
    assert len(fake_child) == 1


@pytest.fixture
def stepper_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    stepper._load.cache_clear()
    yield tmp_path / "cache" / "stepper"
    stepper._load.cache_clear()


@needs_compiler
def test_a_damaged_stepper_is_rebuilt_before_it_is_loaded(stepper_cache, monkeypatch, capsys):
    assert stepper.library() is not None
    (build,) = [p for p in stepper_cache.iterdir() if p.is_dir()]
    library = build / "stepper.so"
    good = library.read_bytes()
    _flip(library)
    stepper._load.cache_clear()  # a new process
    loaded = []
    real = stepper.ctypes.CDLL
    monkeypatch.setattr(
        stepper.ctypes,
        "CDLL",
        lambda p, *a, **k: loaded.append(Path(p).read_bytes()) or real(p, *a, **k),
    )
    assert stepper.library() is not None
    assert loaded == [good]  # never the damaged one
    assert stepper._problem(build) is None
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (
        f"cx_bodysize: the robot's stepper {build} is damaged (stepper.so: its sha256 is not "
        "the one recorded at build time): moving it aside and rebuilding it"
    )
    assert [p.name for p in stepper_cache.iterdir() if p.is_dir()] == [build.name]


@needs_compiler
@pytest.mark.parametrize(
    "damage",
    ["truncated", "no manifest", "manifest without a hash"],
)
def test_a_stepper_without_its_recorded_hash_is_rebuilt(stepper_cache, damage, capsys):
    assert stepper.library() is not None
    (build,) = [p for p in stepper_cache.iterdir() if p.is_dir()]
    if damage == "truncated":
        _truncate(build / "stepper.so")
    elif damage == "no manifest":
        (build / "manifest.json").unlink()
    else:
        (build / "manifest.json").write_text(json.dumps({"kind": "stepper_build"}))
    stepper._load.cache_clear()
    capsys.readouterr()
    assert stepper.library() is not None and stepper._problem(build) is None
    (line,) = capsys.readouterr().err.splitlines()
    assert "is damaged" in line and str(build) in line
