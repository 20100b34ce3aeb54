"""What calling the compiled blocks directly in a kept run saves (``engine.network._direct_step``).

    python benchmarks/direct_steps.py [REPEATS]

The EB of the arena (stepped in short runs from Python) runs the same session of ten cues
of 500 ms, REPEATS times (default 7) with the kept runs' time steps calling each object's
compiled blocks directly and as many times through Brian2's own calls
(``network._DIRECT_STEPS`` off), alternating in one process. Prints one JSON line: the
CPU model, the process time of a session in each way (median), their ratio, and whether
every session gave the same spikes as the first one through Brian2's calls (each session
starts from a new EB of the same seed).
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path


def _session(network, direct: bool) -> tuple[float, bytes]:
    import numpy as np

    from cx_bodysize.eb import EllipsoidBody

    network._DIRECT_STEPS = direct
    eb = EllipsoidBody(seed=1, engine="runtime")
    eb.cue(0.3, 20.0)  # the first run makes the code objects; the later ones keep them
    t0 = time.process_time()
    for i in range(10):
        eb.cue(0.1 * i)
    cpu = time.process_time() - t0
    i, t = eb.spikes()
    return cpu, np.asarray(i).tobytes() + np.asarray(t).tobytes()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    repeats = int(argv[0]) if argv else 7
    if repeats < 1:
        raise SystemExit(f"REPEATS must be >= 1, got {repeats}")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sweep import _cpu

    from cx_bodysize.engine import network

    _session(network, True)  # compiles the modules, if the cache lacks them
    times: dict[str, list[float]] = {"direct": [], "brian2": []}
    spikes = []
    for _ in range(repeats):
        for way in ("brian2", "direct"):
            cpu, s = _session(network, way == "direct")
            times[way].append(cpu)
            spikes.append(s)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(
        json.dumps(
            {
                "cpu": _cpu(),
                "repeats": repeats,
                "session_cpu_s_brian2_calls": round(med["brian2"], 4),
                "session_cpu_s_direct": round(med["direct"], 4),
                "direct_over_brian2": round(med["direct"] / med["brian2"], 3),
                "same_spikes": all(s == spikes[0] for s in spikes),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
