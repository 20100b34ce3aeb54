"""The plan's part of the generated documentation pages: several output neurons, reach
within n steps, on ``docs/reproduction.md`` (its seed-0 run and ``docs/data/plan.csv``).

The report module of ``PlanExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what a
report module is, and why the experiment names it rather than importing it).
"""

from __future__ import annotations

import numpy as np

from cx_bodysize.pages import TUNING_SEEDS, PageFigure, PageInputs, PageSection
from cx_bodysize.report_format import f1, f2, f3, pct, pct1, seeds_of, table

__all__: list[str] = []


def reproduction(i: PageInputs) -> list[str]:
    """Several output neurons: reach within n steps (seed 0 and the 20-seed sweep)."""
    s, t = i.summary("plan"), i.table("plan")
    names, steps = s["neurons"], s["steps"]
    rows = []
    for noise, g in t.groupby("centroid_noise_px"):
        for n, k in zip(names, steps, strict=True):
            err = g[f"boundary_error.{n}"].astype(float)
            rows.append(
                [
                    f"{noise:g} px",
                    f"n = {k} ({n})",
                    len(g),
                    pct(np.mean(err.abs() <= 0.10)),
                    pct1(err.abs().median()),
                    f"{pct1(err.min())} to {pct1(err.max())}",
                    f3(g[f"true_boundary_m.{n}"].median()),
                    f2(g[f"v_th_final.{n}"].median()),
                ]
            )
    decisions = []
    for noise, g in t.groupby("centroid_noise_px"):
        plan = g["test_decisions_per_ball"].astype(float)
        one = g["single_test_decisions_per_ball"].astype(float)
        decisions.append(
            [
                f"{noise:g} px",
                len(g),
                f"{plan.median():.1f}",
                f"{one.median():.1f}",
                pct(np.mean(plan < one)),
                pct(np.mean(g["boundaries_ordered"].astype(bool))),
                f"{g['balls_caught'].min():.0f}",
            ]
        )
    by_ball = s["learn_decisions_by_ball"]
    first, last = by_ball[:5], by_ball[-5:]
    single = s["single"] or {}
    one_by_ball = single.get("learn_decisions_by_ball", [])
    return [
        "## Beyond the paper: several output neurons, reach within n steps",
        "",
        f'One PB drives {len(names)} output neurons; neuron n stands for "reachable after n '
        'steps", and the robot walks the smallest n whose neuron fires, then reaches (docs/'
        "multiple_outputs.md). Each neuron's true boundary is the true reach plus n steps as "
        "measured on the run. `cx-bodysize sweep --file sweeps/plan.toml --out sweeps/plan` ("
        f"{100 * s['config']['tool_length_m']:.0f} cm tool, {s['balls']} learning balls, seeds {seeds_of(t)}; `docs/data/plan.csv`); the plan's "
        f"settings were chosen on the tuning seeds {TUNING_SEEDS}.",
        "",
        *table(
            [
                "camera noise",
                "neuron",
                "runs",
                "within 10%",
                "median abs. error",
                "range of errors",
                "median true boundary (m)",
                "median V_th (mV)",
            ],
            rows,
        ),
        "",
        f"After learning, both models frozen meet the same new balls ({s['config']['test_balls']} "
        "per seed): the plan against the one-neuron protocol trained on the same learning balls.",
        "",
        *table(
            [
                "camera noise",
                "runs",
                "median decisions per ball, plan",
                "median decisions per ball, one neuron",
                "seeds with fewer decisions by the plan",
                "seeds with the boundaries in the order of n",
                "fewest balls caught",
            ],
            decisions,
        ),
        "",
        f"Seed 0 (`results/plan/`): a step of {100 * s['step_length_m']:.2f} cm; decisions per "
        f"ball while learning, the first five balls {first} and the last five {last} (one neuron "
        f"on the same balls: {one_by_ball[:5]} and {one_by_ball[-5:]}); frozen, "
        f"{s['test_decisions_per_ball']:.1f} decisions per test ball against "
        f"{f1(s['single_test_decisions_per_ball'])}.",
        "",
        "![the four thresholds over the plan's decisions](img/reproduce_plan_thresholds.png)",
        "",
        "*V_th of each output neuron (seed 0); a copy of `results/plan/thresholds.png`.*",
        "",
    ]


#: The plan's section of docs/reproduction.md, after the catch trials'.
SECTIONS = (PageSection("reproduction.md", reproduction, order=25),)
#: Its seed-0 thresholds, copied from the reproduce run.
FIGURES = (PageFigure("reproduce_plan_thresholds.png", "plan/thresholds.png"),)
