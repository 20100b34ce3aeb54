"""Where a warm catch experiment spends its time: Chipmunk's steps, the tip path, the
camera, the brain, the rest.

    python benchmarks/catch_share.py [REPEATS] [--json FILE] [--body NAME ...]   # default 3

Runs ``run_catch(CatchConfig(tool_length_m=0.12), 0)`` (the benchmark's catch experiment,
``catch_experiment_s`` in ``benchmarks/bench.py``) once to warm up, then REPEATS times with
the wall time of four parts summed around their calls (no profiler, so no per-call
overhead): the compiled physics steps (``robot_bridge.stepper.Stepper.step``: the servo
loop and ``cpSpaceStep``) and the reach's tip-path targets
(``robot_bridge.kinematics.tip_path_targets``: the inverse kinematics), the camera
(``robot_bridge.camera.PinholeCamera.look``: rendering and detecting the ball) and the
brain (``cx_bodysize.model.BodySizeModel.decide``: the PB network and the decision
neuron). The rest is the loop's logic and the evaluation. Each body's catch experiment is
run (every shipped body unless ``--body`` names some; a wheeled body's physics is its
arm's compiled loop, ``robot_bridge.stepper.ArmStepper.extend``, and pymunk's own
``Space.step`` where it steps in Python), and its learning phase's wall time per decision (``learn_wall_s /
trials``, the median run) is set against Darwin-OP2's (issue 33, target 5). Prints each
run's seconds and shares; ``--json`` writes them with the CPU (``docs/performance.md``, "Where the time
goes", quotes that file, and ``tests/test_docs.py`` holds the page to it).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path


def main(argv: list[str]) -> int:
    import pymunk

    from cx_bodysize.model import BodySizeModel
    from robot_bridge import behaviours, camera, stepper
    from robot_bridge.bodies import body_names
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("repeats", nargs="?", type=int, default=3)
    parser.add_argument("--json", type=Path, help="write the runs' figures here")
    parser.add_argument(
        "--body",
        action="append",
        choices=body_names(),
        help="a body to time (repeat for several; default: every shipped body)",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"REPEATS must be at least 1, got {args.repeats}")
    bodies = args.body or body_names()
    spent = {"steps": 0.0, "tip path": 0.0, "camera": 0.0, "brain": 0.0}

    def timed(part, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - t0

        return wrapper

    for body in bodies:  # warm: builds, caches, the compiled stepper, each body's truth
        run_catch(CatchConfig(tool_length_m=0.12, body=body), 0, figures=False)
    # the physics: the compiled steps (humanoids), the arm's (a wheeled body's scene), and
    # pymunk's own where a scene steps in Python
    stepper.Stepper.step = timed("steps", stepper.Stepper.step)
    stepper.ArmStepper.extend = timed("steps", stepper.ArmStepper.extend)
    pymunk.Space.step = timed("steps", pymunk.Space.step)
    behaviours.tip_path_targets = timed("tip path", behaviours.tip_path_targets)
    camera.PinholeCamera.look = timed("camera", camera.PinholeCamera.look)
    BodySizeModel.decide = timed("brain", BodySizeModel.decide)
    out = {}
    for body in bodies:
        config = CatchConfig(tool_length_m=0.12, body=body)
        runs = []
        for _ in range(args.repeats):
            spent.update({k: 0.0 for k in spent})
            t0 = time.perf_counter()
            result = run_catch(config, 0, figures=False)
            wall = time.perf_counter() - t0
            rest = wall - sum(spent.values())
            shares = ", ".join(f"{k} {v:.2f} s ({v / wall:.0%})" for k, v in spent.items())
            print(f"{body}: {wall:.2f} s: {shares}, the rest {rest:.2f} s ({rest / wall:.0%})")
            s = result.summary
            runs.append(
                {
                    "wall_s": wall,
                    **{f"{k.replace(' ', '_')}_s": v for k, v in spent.items()},
                    "rest_s": rest,
                    "trials": int(s["trials"]),
                    "learn_wall_s": float(s["learn_wall_s"]),
                }
            )
        per = sorted(r["learn_wall_s"] / r["trials"] for r in runs)
        out[body] = {"runs": runs, "ms_per_decision": 1000 * per[len(per) // 2]}
    if "darwin_op2" in out:
        ref = out["darwin_op2"]["ms_per_decision"]
        for v in out.values():
            v["ratio_to_darwin_op2"] = v["ms_per_decision"] / ref
    if args.json is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from sweep import _cpu

        doc = {"machine": platform.platform(), "cpu": _cpu(), "bodies": out}
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
