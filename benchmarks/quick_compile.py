"""What compiling Brian2's Cython code without optimisation costs and saves.

    python benchmarks/quick_compile.py

For the EB (short runs stepped from Python, as in the arena) and the PB network with its
decision neuron (single decisions and a batch of 1000), each in a new process with a new,
empty Cython cache, at ``-O3`` (Brian2's default) and ``-O0``: the first use (compiling
every code object) and warm runs. Prints one JSON line per case.
"""

from __future__ import annotations

import subprocess
import sys

_CASE = r"""
import json, math, sys, tempfile, time
import brian2 as b2
opt, which = sys.argv[1], sys.argv[2]
b2.prefs.codegen.runtime.cython.cache_dir = tempfile.mkdtemp()
args = [a for a in b2.prefs.codegen.cpp.extra_compile_args_gcc if not a.startswith("-O")]
b2.prefs.codegen.cpp.extra_compile_args_gcc = args + [opt]
t0 = time.perf_counter()
if which == "eb":
    from cx_bodysize.engine.runtime import RuntimeRunner
    from cx_bodysize.eb import EllipsoidBody
    eb = EllipsoidBody(seed=1, engine="cython")
    eb._runner.quick_compile = False  # the flags set above, not the EB's own
    eb.cue(math.radians(30), 300.0); eb.rotate(0.5); eb.hold(100)
    t1 = time.perf_counter()
    for _ in range(20):
        eb.hold(50.0)
    warm = {"runs_20_s": time.perf_counter() - t1}
else:
    from cx_bodysize import BodySizeModel
    m = BodySizeModel(seed=0, engine="cython")
    m.decide(0.7, 0.9)
    t1 = time.perf_counter()
    for _ in range(20):
        m.decide(0.7, 0.9)
    t2 = time.perf_counter()
    m.network.run_batch([0.5] * 1000, [0.8] * 1000, v_th=1.0)
    t3 = time.perf_counter()
    m.network.run_batch([0.5] * 1000, [0.8] * 1000, v_th=1.0)
    warm = {"decisions_20_s": t2 - t1, "batch_1000_s": time.perf_counter() - t3}
print(json.dumps({"network": which, "opt": opt, "first_use_s": t1 - t0, **warm}))
"""


def main() -> int:
    for which in ("eb", "pb"):
        for opt in ("-O3", "-O0"):
            out = subprocess.run(
                [sys.executable, "-c", _CASE, opt, which],
                capture_output=True,
                text=True,
                check=True,
            )
            print(out.stdout.strip().splitlines()[-1], flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
