"""Where a warm catch experiment spends its time: Chipmunk's steps, the tip path, the rest.

    python benchmarks/catch_share.py [REPEATS]      # default 3

Runs ``run_catch(CatchConfig(tool_length_m=0.12), 0)`` (the benchmark's catch experiment,
``catch_experiment_s`` in ``benchmarks/bench.py``) once to warm up, then REPEATS times with
the wall time of two parts summed around their calls (no profiler, so no per-call
overhead): the compiled physics steps (``robot_bridge.stepper.Stepper.step``: the servo
loop and ``cpSpaceStep``) and the reach's tip-path targets
(``robot_bridge.kinematics.tip_path_targets``: the inverse kinematics). The rest is the
camera, the brain's decisions and the loop's logic. Prints each run's seconds and shares.
"""

from __future__ import annotations

import sys
import time


def main(argv: list[str]) -> int:
    from robot_bridge import behaviours, stepper
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    repeats = int(argv[0]) if argv else 3
    spent = {"steps": 0.0, "tip path": 0.0}

    def timed(part, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - t0

        return wrapper

    config = CatchConfig(tool_length_m=0.12)
    run_catch(config, 0, figures=False)  # warm: builds, caches, the compiled stepper
    stepper.Stepper.step = timed("steps", stepper.Stepper.step)
    behaviours.tip_path_targets = timed("tip path", behaviours.tip_path_targets)
    for _ in range(repeats):
        spent.update({k: 0.0 for k in spent})
        t0 = time.perf_counter()
        run_catch(config, 0, figures=False)
        wall = time.perf_counter() - t0
        rest = wall - sum(spent.values())
        shares = ", ".join(f"{k} {v:.2f} s ({v / wall:.0%})" for k, v in spent.items())
        print(f"catch {wall:.2f} s: {shares}, the rest {rest:.2f} s ({rest / wall:.0%})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
