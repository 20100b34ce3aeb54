"""The robot at a gap's part of the generated documentation pages: the passable neuron on
``docs/reproduction.md`` (its seed-0 run and ``docs/data/gap_robot.csv``) and the figure of
its attempts and failures beside the fly's (``docs/img/gap_robot_vs_fly.png``).

The report module of ``GapRobotExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what
a report module is, and why the experiment names it rather than importing it). Its pooled
curves (:func:`pooled_gap_curves`) are also the opening's figure's middle panel.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from cx_bodysize.pages import TUNING_SEEDS, PageFigure, PageInputs, PageSection
from cx_bodysize.report_format import f2, pct, pct1, seeds_of, table

__all__ = ["gap_robot_figure", "pooled_gap_curves"]


def pooled_gap_curves(t: pd.DataFrame) -> dict:
    """Per stride setting: the test widths (m) and the pooled attempt, failure and crossing
    fractions over every run's frozen test (from the ``*_by_mm`` columns)."""
    out = {}
    for fraction, g in t.groupby("stride_reach_fraction"):
        mm = sorted(int(c.split(".")[1]) for c in g.columns if c.startswith("approaches_by_mm."))
        n = np.array([g[f"approaches_by_mm.{w}"].sum() for w in mm], dtype=float)
        att = np.array([g[f"attempts_by_mm.{w}"].sum() for w in mm], dtype=float)
        fail = np.array([g[f"failures_by_mm.{w}"].sum() for w in mm], dtype=float)
        widths = np.array(mm) / 1000.0
        crossed = (att - fail) / n
        out[float(fraction)] = {
            "widths_m": widths,
            "attempt": att / n,
            "failure": fail / n,
            "crossed": crossed,
            "failure_peak_m": float(widths[int(np.argmax(fail))]) if fail.max() > 0 else math.nan,
            "widest_crossed_p50_m": float(widths[crossed >= 0.5].max())
            if (crossed >= 0.5).any()
            else math.nan,
        }
    return out


def reproduction(i: PageInputs) -> list[str]:
    """The robot at a gap: the passable neuron (seed 0 and the 20-seed sweep)."""
    s, t = i.summary("gap_robot"), i.table("gap_robot")
    pooled = pooled_gap_curves(t)
    rows = []
    default = float(s["config"]["stride_reach_fraction"])
    for fraction, g in t.groupby("stride_reach_fraction"):
        err = g["gap_error"].astype(float)
        p = pooled[float(fraction)]
        rows.append(
            [
                f"{fraction:g}" + (" (default)" if float(fraction) == default else ""),
                len(g),
                f"{100 * g['true_stride_m'].median():.1f}",
                pct(np.mean(err.abs() <= 0.10)),
                pct1(err.abs().median()),
                f"{pct1(err.min())} to {pct1(err.max())}",
                f2(g["v_th_final"].median()),
                f"{100 * g['widest_crossed_p50_m'].median():.0f}",
                f"{100 * p['widest_crossed_p50_m']:.0f}",
                f"{100 * p['failure_peak_m']:.0f}",
            ]
        )
    mine = t[t["stride_reach_fraction"].astype(float) == default]
    within = float(np.mean(mine["gap_error"].astype(float).abs() <= 0.10))
    return [
        "## Beyond the paper: a gap the robot can step across",
        "",
        "The humanoid version of the fly's gap climbing (docs/multiple_outputs.md): the robot stands "
        "at the near edge of a gap, takes the parallax of a red mark on the far edge (stand, crouch), "
        'and its "passable" output neuron decides; if it fires, the robot strides, and the physics '
        "decides whether the foot lands on the far floor or drops into the gap. Eq. 3 tunes the "
        "neuron from those outcomes. The true largest gap is the widest the stride crosses, found by "
        "bisection on the physics; the learned one is the widest the frozen neuron calls passable "
        "through a noise-free camera. `cx-bodysize sweep --file sweeps/gap_robot.toml --out "
        f"sweeps/gap_robot` ({s['gaps']} learning gaps, camera noise "
        f"{s['config']['centroid_noise_px']:g} px, seeds {seeds_of(t)}; `docs/data/gap_robot.csv`); "
        f"the settings were chosen on the tuning seeds {TUNING_SEEDS}. The shorter strides (a smaller "
        "`stride_reach_fraction`) are the same brain on other bodies.",
        "",
        *table(
            [
                "stride reach fraction",
                "runs",
                "median true stride (cm)",
                "within 10%",
                "median abs. error",
                "range of errors",
                "median V_th (mV)",
                "widest gap crossed in half the approaches, median of the seeds (cm)",
                "the same, pooled (cm)",
                "most failures at, pooled (cm)",
            ],
            rows,
        ),
        "",
        f"With the default stride the learned largest gap is within 10% of the true one in "
        f"{pct(within)} of the seeds. After learning, each frozen robot met every gap from 0 to "
        f"{100 * s['config']['test_max_m']:.0f} cm {s['config']['test_repeats']} times; pooled over "
        "the seeds, the attempts and the failures against gap width, beside the fly's (seed 0 of "
        "`results/gap/`, light-reared flies):",
        "",
        "![attempts and failures at gaps: the robot beside the fly](img/gap_robot_vs_fly.png)",
        "",
        f"Seed 0 (`results/gap_robot/`): V_th {s['v_th_start']:.2f} -> {s['v_th_final']:.2f} mV, "
        f"learned largest gap {100 * s['learned_gap_m']:.1f} cm against a true stride of "
        f"{100 * s['true_stride_m']:.1f} cm ({pct1(s['gap_error'])}); {s['failures']} feet in the "
        f"gap in {s['attempts']} strides over {s['trials']} gaps.",
        "",
    ]


def gap_robot_figure(t: pd.DataFrame, fly: dict, path: Path) -> None:
    """The pooled attempt and failure curves of the robot beside the fly's (docs/img)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_r) = plt.subplots(1, 2, figsize=(10, 3.6))
    for j, name in enumerate(("light_small", "light_large")):
        c = fly["conditions"][name]
        gaps = np.asarray(c["gaps_mm"])
        fail = np.asarray(c["failures"]) / np.asarray(c["approaches"])
        ax_f.plot(gaps, c["attempt_rate"], "o-", color=f"C{j}", label=f"{name}: attempted")
        ax_f.plot(gaps, fail, "s--", color=f"C{j}", label=f"{name}: failed")
    ax_f.set(xlabel="gap width (mm)", ylabel="fraction of approaches", ylim=(-0.03, 1.03))
    ax_f.set_title("Fly (seed 0, results/gap)", fontsize=10)
    ax_f.legend(fontsize=7)
    for j, (fraction, p) in enumerate(sorted(pooled_gap_curves(t).items(), reverse=True)):
        w = 100 * p["widths_m"]
        ax_r.plot(w, p["attempt"], "o-", color=f"C{j + 2}", label=f"stride {fraction:g}: attempted")
        ax_r.plot(w, p["failure"], "s--", color=f"C{j + 2}", label=f"stride {fraction:g}: failed")
    ax_r.set(xlabel="gap width (cm)", ylabel="fraction of approaches", ylim=(-0.03, 1.03))
    ax_r.set_title("Darwin-OP, frozen after learning (20 seeds pooled)", fontsize=10)
    ax_r.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The robot at a gap's section of docs/reproduction.md, after the plan's.
SECTIONS = (PageSection("reproduction.md", reproduction, order=27),)
#: Its pooled attempts and failures beside the fly's seed-0 run (``results/gap/``).
FIGURES = (
    PageFigure(
        "gap_robot_vs_fly.png",
        draw=lambda i, path: gap_robot_figure(i.table("gap_robot"), i.summary("gap"), path),
    ),
)
