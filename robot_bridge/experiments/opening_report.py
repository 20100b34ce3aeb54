"""The opening's part of the generated documentation pages: the figure of attempts and
failures against the obstacle for the three passing tasks (``docs/img/passing_three_tasks.png``,
shown by ``docs/multiple_outputs.md``): the fly's gap, the robot's gap and the lintel, each
pooled over its sweep table.

The report module of ``OpeningExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what
a report module is, and why the experiment names it rather than importing it); no page has
a generated section of the opening.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cx_bodysize.fly.report import fly_limits_mm, pooled_fly_curves
from cx_bodysize.pages import MissingResults, PageFigure
from robot_bridge.experiments.gap_robot_report import pooled_gap_curves
from robot_bridge.experiments.opening import PASS

__all__ = ["passing_figure", "pooled_opening_curves"]


def pooled_opening_curves(t: pd.DataFrame) -> dict:
    """The opening's frozen test pooled over the runs of ``t`` (``docs/data/opening.csv``):
    the test heights (m), the approaches summed over the runs at each, and per pass (upright,
    crouched) the fraction of those approaches passed that way and the fraction that touched
    the lintel (from the ``*_by_mm`` columns), with each pass's true clearance (m, the
    table's ``true_clearance_m.passes_*``: the same on every run of a body and helmet)."""
    mm = sorted(int(c.split(".")[1]) for c in t.columns if c.startswith("approaches_by_mm."))
    if not mm:
        raise MissingResults(
            "docs/data/opening.csv has no approaches_by_mm.* columns: rerun `cx-bodysize sweep "
            "--file sweeps/opening.toml --out sweeps/opening --workers 1`"
        )
    n = np.array([t[f"approaches_by_mm.{h}"].sum() for h in mm], dtype=float)
    out = {"heights_m": np.array(mm) / 1000.0, "approaches": n, "runs": len(t)}
    for o in PASS:
        att = np.array([t[f"attempts_{o}_by_mm.{h}"].sum() for h in mm], dtype=float)
        con = np.array([t[f"contacts_{o}_by_mm.{h}"].sum() for h in mm], dtype=float)
        true = t[f"true_clearance_m.passes_{o}"].astype(float)
        if true.max() - true.min() > 1e-9:
            raise ValueError(f"the runs of the table have different true {o} clearances")
        out[o] = {"attempt": att / n, "contact": con / n, "true_clearance_m": float(true.iloc[0])}
    return out


def passing_figure(
    gap: pd.DataFrame,
    gap_robot: pd.DataFrame,
    opening: pd.DataFrame,
    path: Path,
    default_stride: float,
) -> None:
    """Attempts and failures against the obstacle in three panels (docs/img): the fly's gap
    (light-reared small and large flies, pooled over ``docs/data/gap.csv``), the robot's gap (the default stride, pooled over
    ``docs/data/gap_robot.csv``) and the lintel (pooled over ``docs/data/opening.csv``),
    each with a dotted line at the true limit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_g, ax_o) = plt.subplots(1, 3, figsize=(14, 3.8))
    limits = fly_limits_mm(gap)
    flies = pooled_fly_curves(gap)
    for j, (name, c) in enumerate(flies.items()):
        ax_f.plot(c["gaps_mm"], c["attempt"], "o-", color=f"C{j}", label=f"{name}: attempted")
        ax_f.plot(c["gaps_mm"], c["failure"], "s--", color=f"C{j}", label=f"{name}: failed")
        ax_f.axvline(limits[name], color=f"C{j}", ls=":", lw=1.2)
    ax_f.set(xlabel="gap width (mm)", ylabel="fraction of approaches", ylim=(-0.03, 1.03))
    ax_f.set_title(f"Fly at a gap ({len(gap)} seeds pooled)", fontsize=10)
    ax_f.legend(fontsize=7)
    p = pooled_gap_curves(gap_robot)[default_stride]
    mine = gap_robot[gap_robot["stride_reach_fraction"].astype(float) == default_stride]
    ax_g.plot(100 * p["widths_m"], p["attempt"], "o-", color="C2", label="attempted (stride)")
    ax_g.plot(100 * p["widths_m"], p["failure"], "s--", color="C2", label="failed (foot in gap)")
    ax_g.axvline(100 * mine["true_stride_m"].median(), color="k", ls=":", lw=1.2)
    ax_g.set(xlabel="gap width (cm)", ylim=(-0.03, 1.03))
    ax_g.set_title(f"Darwin-OP at a gap ({len(mine)} seeds pooled)", fontsize=10)
    ax_g.legend(fontsize=7)
    q = pooled_opening_curves(opening)
    h = 100 * q["heights_m"]
    for o, col in zip(PASS, ("C0", "C1"), strict=True):
        ax_o.plot(h, q[o]["attempt"], "o-", color=col, label=f"{o}: attempted")
        ax_o.plot(h, q[o]["contact"], "x--", color=col, label=f"{o}: contact")
        ax_o.axvline(100 * q[o]["true_clearance_m"], color=col, ls=":", lw=1.2)
    ax_o.set(xlabel="lintel height (cm)", ylim=(-0.03, 1.03))
    ax_o.set_title(f"Darwin-OP2 under a lintel ({q['runs']} seeds pooled)", fontsize=10)
    ax_o.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


SECTIONS = ()
#: The three passing tasks side by side (``docs/data/gap.csv``, ``gap_robot.csv`` at the
#: robot's default stride, ``opening.csv``).
FIGURES = (
    PageFigure(
        "passing_three_tasks.png",
        draw=lambda i, path: passing_figure(
            i.table("gap"),
            i.table("gap_robot"),
            i.table("opening"),
            path,
            float(i.summary("gap_robot")["config"]["stride_reach_fraction"]),
        ),
    ),
)
