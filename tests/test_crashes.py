"""Issue 32, item 1: a crash inside a library loaded into the process (a fatal signal in a
build that passed its sha256 check) is said in one line naming the build, and the build is
rebuilt once, or refused (cx_bodysize.engine.crashes).

Each library here has the content its manifest records (the sha256 check passes) but
crashes: the stepper's own source with a null store at the entry of ``cx_step``, or the
compiled network's ``cx_lib.cpp`` with one at the entry of its run, compiled into the
build's folder in place of the real one. A subprocess that uses it must die of SIGSEGV,
saying so in one line; the next process must say in one line that the build crashed,
rebuild it and give the right results; a second crash refuses the library. A process
killed with SIGKILL while in a call, or one that crashes outside the library, must leave no
crash report.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cx_bodysize.engine import compiled, crashes, select
from robot_bridge import stepper

ROOT = Path(__file__).resolve().parents[1]
needs_compiler = pytest.mark.skipif(
    not select.compiler_available(), reason="no C++ compiler or make"
)
#: The stepper's crash: a store through a null pointer at the entry of cx_step.
_ENTRY = "CX_CALL_BEGIN;\n    for (long i"
_NULL_STORE = "CX_CALL_BEGIN;\n    *(volatile int *)0 = 0;\n    for (long i"
#: A stepper that never returns from cx_step (to be killed in a call).
_SPIN = "CX_CALL_BEGIN;\n    for (;;) cx_in_call = 1;\n    for (long i"

#: A process that crouches the robot (its stepper's steps) and prints the state it ends in.
_CROUCH = """
import json
from robot_bridge import behaviours
from robot_bridge.scene import CatchScene
scene = CatchScene(ball_distance_m=0.3, seed=201)
print("stepping", flush=True)
behaviours.crouch(scene)
bodies = list(scene.robot.bodies.values())
state = [(tuple(b.position), b.angle, tuple(b.velocity)) for b in bodies]
compiled = bool(scene._stepper is not None and scene._stepper._library)
print(json.dumps({"state": state, "compiled": compiled}))
"""


def _env(cache: Path, **extra: str) -> dict:
    env = dict(os.environ, CX_BODYSIZE_CACHE_DIR=str(cache), CX_BODYSIZE_PREFETCH="0", **extra)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("CX_BODYSIZE_QUIET", None)
    return env


def _python(code: str, cache: Path, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=_env(cache, **extra),
        cwd=ROOT,
        timeout=900,
        check=False,
    )


def _lines(stderr: str, word: str = "crashed") -> list[str]:
    return [line for line in stderr.splitlines() if word in line]


def _recompile_stepper(build: Path, change: tuple[str, str]) -> None:
    """Put a stepper made from the source with ``change`` in ``build``, its size and sha256
    in the manifest (so that it passes the content check), keeping the build's identity."""
    source = stepper._SOURCE.replace(*change)
    assert source != stepper._SOURCE
    (build / "changed.c").write_text(source)
    out = build / "changed.so"
    compiler = os.environ.get("CC", "cc")
    subprocess.run(
        [compiler, "-O2", "-fPIC", "-shared", str(build / "changed.c"), "-o", str(out)],
        check=True,
    )
    os.replace(out, build / stepper._LIBRARY)
    manifest = json.loads((build / stepper._MANIFEST).read_text())
    manifest.update(size=(build / stepper._LIBRARY).stat().st_size)
    manifest.update(sha256=stepper._sha256(build / stepper._LIBRARY))
    (build / stepper._MANIFEST).write_text(json.dumps(manifest))
    assert stepper._problem(build) is None


@pytest.fixture
def stepper_cache(tmp_path, monkeypatch):
    """A cache with a stepper build; its folder, and the state a crouch ends in."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(cache))
    stepper._load.cache_clear()
    if stepper.library() is None:
        pytest.skip("no C compiler")
    stepper._load.cache_clear()
    (build,) = [p for p in (cache / "stepper").iterdir() if p.is_dir()]
    monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", "0")  # the Python steps, here
    namespace: dict = {}
    exec(compile(_CROUCH, "<crouch>", "exec"), namespace)
    monkeypatch.delenv("CX_BODYSIZE_FAST_STEP")
    yield cache, build, json.loads(json.dumps(namespace["state"]))
    stepper._load.cache_clear()


def _crouch(cache: Path) -> tuple[subprocess.CompletedProcess, dict | None]:
    proc = _python(_CROUCH, cache)
    last = proc.stdout.splitlines()[-1] if proc.returncode == 0 else None
    return proc, json.loads(last) if last else None


@pytest.mark.slow
def test_a_stepper_that_crashes_says_so_then_is_rebuilt_then_refused(stepper_cache):
    cache, build, reference = stepper_cache
    key = build.name
    _recompile_stepper(build, (_ENTRY, _NULL_STORE))
    proc, _ = _crouch(cache)
    assert proc.returncode == -signal.SIGSEGV  # it still dies of the signal ...
    (line,) = _lines(proc.stderr)  # ... saying so, in one line naming the build
    pid = int(line.split(" in process ")[1].split(";")[0])
    assert line == (
        f"cx_bodysize: the robot's stepper build {key} at {build} crashed with SIGSEGV in "
        f"process {pid}; its next use rebuilds it"
    )
    record = build.parent / f"{key}.crashes"
    assert [c[1:] for c in crashes.read_record(record)] == [(pid, "SIGSEGV")]

    proc, out = _crouch(cache)  # the next process: one line, a rebuild, the right steps
    assert proc.returncode == 0, proc.stderr
    assert _lines(proc.stderr) == [
        f"cx_bodysize: the robot's stepper build {key} at {build} crashed with SIGSEGV in "
        f"process {pid}; rebuilding it"
    ]
    assert out == {"state": reference, "compiled": True}
    assert stepper._problem(build) is None and not (build / "changed.c").exists()

    proc, out = _crouch(cache)  # the rebuilt one is used, saying nothing
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
    assert out == {"state": reference, "compiled": True}

    _recompile_stepper(build, (_ENTRY, _NULL_STORE))  # the rebuilt one crashes too
    proc, _ = _crouch(cache)
    assert proc.returncode == -signal.SIGSEGV
    (line,) = _lines(proc.stderr)
    assert line.endswith("it is the rebuild of a build that crashed too: it is not loaded again")
    proc, out = _crouch(cache)  # refused: the robot steps in Python, the same steps
    assert proc.returncode == 0, proc.stderr
    (line,) = _lines(proc.stderr)
    assert line.startswith(f"cx_bodysize: the robot's stepper build {key} at {build} crashed")
    assert line.endswith(f"it is not loaded again (see {record}); the robot steps in Python")
    assert out == {"state": reference, "compiled": False}
    assert len(crashes.read_record(record)) == 2


@pytest.mark.slow
def test_a_stepper_user_killed_in_a_call_leaves_no_crash_report(stepper_cache):
    cache, build, _ = stepper_cache
    _recompile_stepper(build, (_ENTRY, _SPIN))
    proc = subprocess.Popen(
        [sys.executable, "-c", _CROUCH],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(cache),
        cwd=ROOT,
    )
    assert proc.stdout.readline() == "stepping\n"
    time.sleep(1.0)  # in cx_step, which never returns
    assert proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL and not _lines(err)
    assert not list(build.parent.glob("*.crashes"))
    # The next process loads the same build, saying nothing (it does not step: it spins).
    check = "from robot_bridge import stepper; assert stepper.library() is not None"
    built_at = json.loads((build / stepper._MANIFEST).read_text())["built_at"]
    again = _python(check, cache)
    assert again.returncode == 0 and not again.stderr.strip(), again.stderr
    assert json.loads((build / stepper._MANIFEST).read_text())["built_at"] == built_at


def test_a_crash_outside_the_library_is_not_the_builds(stepper_cache):
    cache, build, _ = stepper_cache
    crash = _CROUCH + "\nimport ctypes; ctypes.string_at(0)\n"  # after its steps, in Python
    proc = _python(crash, cache)
    assert proc.returncode == -signal.SIGSEGV and not _lines(proc.stderr), proc.stderr
    assert not list(build.parent.glob("*.crashes"))
    ident = stepper._ident(build)
    assert crashes.verdict("the build", build, ident) == (None, None)  # used as it is


# -- the record and its verdicts (no compiler needed) -----------------------------------------
def test_the_verdicts_of_a_crash_record(tmp_path):
    build = tmp_path / "k1"
    build.mkdir()
    record = crashes.record_path(build)
    assert record == tmp_path / "k1.crashes"
    assert crashes.verdict("the build k1", build, "1.5") == (None, None)  # no record: a stat
    record.write_text("1.5 41 SIGBUS\n2.5 4")  # a line cut short is not a crash
    assert crashes.read_record(record) == [("1.5", 41, "SIGBUS")]
    assert crashes.verdict("the build k1", build, "1.5") == (
        "rebuild",
        f"the build k1 at {build} crashed with SIGBUS in process 41; rebuilding it",
    )
    assert crashes.verdict("the build k1", build, "2.5") == (None, None)  # its rebuild
    record.write_text("1.5 41 SIGBUS\n2.5 42 SIGSEGV\n")
    action, line = crashes.verdict("the build k1", build, "2.5")
    assert action == "refuse" and "SIGSEGV in process 42, and so did the build before" in line
    action, line = crashes.verdict("the build k1", build, "3.5")
    assert action == "refuse" and "two of its builds crashed" in line


def test_the_cache_commands_remove_crash_records(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path))
    root = compiled.cache_dir()
    (root / "live").mkdir(parents=True)
    for key in ("live", "gone"):
        (root / f"{key}.crashes").write_text("1.5 41 SIGSEGV\n")
    compiled.prune_cache()  # the record of a build that is gone goes
    assert sorted(p.name for p in root.glob("*.crashes")) == ["live.crashes"]
    compiled.clear_cache()  # every record goes
    assert not list(root.glob("*.crashes"))


# -- the compiled network's library -------------------------------------------------------------
#: A process that makes one compiled decision of a small PB network (in the process: its
#: build's cx_lib.so) and prints its spikes and winner.
_DECIDE = """
import json, math
import numpy as np
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams
net = ParallaxNetwork(
    ParallaxParams(n=8, gain_step=0.5), engine="standalone", readout=DecisionNeuron()
)
est = net.estimate(math.radians(25), math.radians(34))
spikes = [np.asarray(x).tolist() for x in (*est.layer1_spikes, *est.layer2_spikes)]
print(json.dumps({"spikes": spikes, "winner": est.winner}))
"""
_RUN_ENTRY = "CX_CALL_BEGIN;\n    int failed = cx_run();"


@pytest.mark.slow
@needs_compiler
def test_a_compiled_library_that_crashes_says_so_and_is_rebuilt(tmp_path):
    cache = tmp_path / "cache"
    first = _python(_DECIDE, cache)
    assert first.returncode == 0, first.stderr[-3000:]
    reference = json.loads(first.stdout.splitlines()[-1])
    (build,) = [p for p in (cache / "standalone").iterdir() if p.is_dir()]
    # Its run crashes: a null store at the entry of cx_lib_run, compiled in, and the
    # manifest's sizes and sha256 those of the new library (the content check passes).
    source = build / "cx_lib.cpp"
    text = source.read_text()
    assert text.count(_RUN_ENTRY) == 1
    source.write_text(
        text.replace(_RUN_ENTRY, _RUN_ENTRY.replace(";", ";\n    *(volatile int *)0 = 0;", 1))
    )
    make = subprocess.run(["make", "cx_lib.so"], cwd=build, capture_output=True, text=True)
    assert make.returncode == 0, make.stdout + make.stderr
    manifest = compiled._read_manifest(build / compiled._MANIFEST)
    compiled._write_manifest(build, manifest)
    compiled._VERIFIED.clear()
    assert compiled._problem(build, compiled._read_manifest(build / compiled._MANIFEST)) is None

    crashed = _python(_DECIDE, cache)
    assert crashed.returncode == -signal.SIGSEGV, crashed.stderr[-3000:]
    (line,) = _lines(crashed.stderr)
    pid = int(line.split(" in process ")[1].split(";")[0])
    assert line == (
        f"cx_bodysize: the build {build.name} at {build} crashed with SIGSEGV in process "
        f"{pid}; its next use rebuilds it"
    )

    healed = _python(_DECIDE, cache)
    assert healed.returncode == 0, healed.stderr[-3000:]
    assert _lines(healed.stderr) == [
        f"cx_bodysize: the build {build.name} at {build} crashed with SIGSEGV in process "
        f"{pid}; rebuilding it"
    ]
    assert json.loads(healed.stdout.splitlines()[-1]) == reference
    rebuilt = compiled._read_manifest(build / compiled._MANIFEST)
    assert rebuilt["built_at"] != manifest["built_at"]
