"""benchmarks/floor.c, the floor that docs/performance.md measures the batches against,
computes what it says: with the benchmark's optimising flags it gives the spikes of an
unoptimised build, and it simulates whole blocks of identical estimates."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    return load_script("benchmarks/bench.py")


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc, as the benchmark does")
def test_the_optimised_floor_fires_as_an_unoptimised_one(tmp_path):
    bench = _bench()
    gcc = shutil.which("gcc")
    fast = bench.build_floor(gcc, tmp_path / "fast")
    plain = bench.build_floor(gcc, tmp_path / "plain", ("-O0",))
    runs = {}
    for exe in (fast, plain):
        out = subprocess.run(
            [str(exe), "100", "90", "375"], capture_output=True, text=True, check=True
        )
        seconds, fired, simulated = out.stdout.split()
        assert float(seconds) > 0
        runs[exe.name] = (int(fired), int(simulated))
    fired, simulated = runs["fast"]
    assert runs["fast"] == runs["plain"]
    assert simulated == 128  # 100 estimates in whole blocks of 64
    assert fired > 0 and fired % simulated == 0  # every estimate the same network and input


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc, as the benchmark does")
def test_the_floor_refuses_bad_arguments(tmp_path):
    exe = _bench().build_floor(shutil.which("gcc"), tmp_path / "floor", ("-O0",))
    out = subprocess.run([str(exe), "0", "90", "375"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "BATCH >= 1" in out.stderr and "got 0 90 375" in out.stderr
