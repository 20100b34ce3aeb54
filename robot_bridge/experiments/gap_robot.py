"""A gap the robot can step across: a "passable" output neuron tuned by its own strides.

The paper's conclusion names a second aspect a separately tuned output neuron could
represent, "the possibility to pass through a door depending on its own body occupancy";
the fly experiment that motivates the whole model is gap crossing (Pick and Strauss 2005,
:mod:`cx_bodysize.fly`). Here the humanoid meets it: the side-view Darwin-OP stands at the
near edge of a gap of width W (:class:`~robot_bridge.stride.GapScene`), takes the parallax
of a red mark on the far edge (stand, crouch), and its ``passable`` neuron decides. If it
fires the robot strides (:func:`~robot_bridge.stride.stride`): the physics decides whether
the foot lands on the far floor. A foot in the gap ends the trial and the robot is put back.
Eq. 3 tunes the neuron from the outcomes: a foot in the gap after firing raises V_th; when
the neuron is silent the robot sometimes strides anyway (exploration), and a landing then
lowers V_th.

Protocol. ``gaps`` gaps of widths drawn uniformly from [gap_min_m, gap_max_m], one decision
each, the robot stopping 0 to ``edge_margin_max_m`` short of the edge (where its walk ends).
Then the frozen neuron meets every width of a test grid ``test_repeats`` times: the fraction
of approaches with an attempt and with a failed attempt, against the gap width, is the
robot's version of the fly's attempt and failure curves. The learned largest passable gap
is the neuron's decision boundary in k, turned into a distance through the body's own k(d)
(a noise-free camera, the mark at each distance), minus the mark's radius; the true one is
the widest gap the stride crosses from the edge, found by bisection on the physics
(:func:`~robot_bridge.stride.true_stride_m`).

The experiment ``gap-robot`` writes ``strides.csv`` (one row per decision, learning and
test), ``model.json`` (the trained :class:`~cx_bodysize.model.MultiOutputModel` with its
one neuron ``passable``), the figures ``threshold.png`` and ``curves.png``, and
``summary.json``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.geometry import parallax_ratio
from cx_bodysize.model import MultiOutputModel
from cx_bodysize.plasticity import Outcome
from robot_bridge.agent import BodySizeAgent
from robot_bridge.experiments.common import Recorder, RecordsBody, output_model, robot_nwb
from robot_bridge.loop import OUTCOME_COLUMNS, PARALLAX_COLUMNS, TIME_COLUMNS
from robot_bridge.stride import GapScene, MarkParams, true_stride_m
from robot_bridge.tasks.base import network_angles, run_episode
from robot_bridge.tasks.gap import GapEnv, GapRobotConfig, gap_streams

__all__ = [
    "GapRobotConfig",
    "GapRobotExperiment",
    "GapRobotSummary",
    "EXPERIMENT",
    "STRIDE_COLUMNS",
    "run_gap_robot",
]

#: The neuron's name.
PASSABLE = "passable"

#: Columns of ``strides.csv``: one row per decision.
STRIDE_COLUMNS = (
    *("phase", "trial", "gap_m", "edge_margin_m", "mark_distance_m", *PARALLAX_COLUMNS),
    *("fired", *OUTCOME_COLUMNS, "v_th", *TIME_COLUMNS),
)


@functools.lru_cache(maxsize=8)
def _k_curve(mark: MarkParams, lo_m: float, hi_m: float, step_m: float, body=None) -> tuple:
    """Mark distances from the toes (m), the network's angles and Eq. 1's k measured at each
    through a noise-free camera, the robot at the very edge: the body's own view of gaps."""
    grid = np.arange(lo_m, hi_m + 1e-9, step_m)
    scene = GapScene(float(grid[0]) - mark.radius_m, 0, mark=mark, body=body)
    k = np.full(grid.size, np.nan)
    angles = []
    for i, d in enumerate(grid):
        scene.set_gap(float(d) - mark.radius_m, 0.0)
        angles.append(network_angles(*scene.acquire_parallax()[:2]))
        if angles[-1] is not None:
            k[i] = parallax_ratio(*angles[-1])
    return grid, tuple(angles), k


def learned_gap(
    model: MultiOutputModel, mark: MarkParams, hi_m: float, step_m: float = 0.0025, body=None
):
    """The widest gap (m) the frozen neuron calls passable, seen from the very edge.

    The neuron decides on the angles a noise-free camera measures with the mark at each
    distance of a grid (one batched run); the learned largest gap is halfway between the
    widest firing distance and the next one, minus the mark's radius (0 if it fires
    nowhere, inf if at the grid's end). Its decision boundary in k alone would not do: the
    PB decodes k = D/E with an error that depends on alpha, and near the feet alpha is far
    from the 45 degrees of ``boundary_k``; and around a gap of 13 cm the mark lies on the
    line of the camera's stand-to-crouch displacement, where alpha and beta vanish and no
    neuron fires at any V_th (docs/multiple_outputs.md). Returns (gap, the grid, fired).
    """
    grid, angles, _ = _k_curve(mark, mark.radius_m, hi_m + mark.radius_m, step_m, body)
    usable = np.array([a is not None for a in angles])
    fired = np.zeros(grid.size, dtype=bool)
    if usable.any():
        ab = np.array([a for a in angles if a is not None])
        fired[usable] = model.fires_batch(ab[:, 0], ab[:, 1])[:, model.names.index(PASSABLE)]
    if not fired.any():
        return 0.0, grid, fired
    i = int(np.flatnonzero(fired)[-1])
    if i == grid.size - 1:
        return math.inf, grid, fired
    return float(0.5 * (grid[i] + grid[i + 1]) - mark.radius_m), grid, fired


def _row(before: dict, record: dict, after: dict) -> dict:
    """A row of ``strides.csv`` from the observation's info, the agent's record and the
    step's info."""
    return {
        "phase": before["phase"],
        "trial": before["trial"],
        "gap_m": before["gap_m"],
        "edge_margin_m": before["edge_margin_m"],
        "mark_distance_m": before["mark_distance_m"],  # ground truth, for the record only
        "t_start_s": before["t_start_s"],
        "alpha": before["alpha_signed"],
        "beta": before["beta_signed"],
        "E_m": before["E_m"],
        "k": record["k"],
        "fired": bool(record["fired"].get(PASSABLE, False)),
        "explore": record["explore"],
        "attempted": record["attempted"],
        "success": record["success"],
        "outcome": record["outcome"],
        "v_th": record["v_th"][PASSABLE],
        "t_stop_s": after["t_stop_s"],
    }


@dataclass(frozen=True, kw_only=True)
class GapRobotSummary(Summary):
    """The summary of a ``gap_robot`` run (``summary.json``), besides the run's fields.

    Attributes
    ----------
    neuron : str
        The output neuron's name (``passable``).
    gaps : int
        Gaps met in the learning phase.
    trials, attempts, failures : int
        Decisions, strides tried and strides that put a foot in the gap, while learning.
    outcomes : dict of str -> int
        Learning decisions by Eq. 3 outcome.
    v_th_start, v_th_final : float, mV
        V_th before and after learning.
    v_th_trace : list of float, mV
        V_th after each learning decision.
    boundary_k : float
        The neuron's decision boundary in k = D/E.
    mark_radius_m : float, m
        The radius of the far edge's mark, whose parallax is measured.
    true_stride_m : float, m
        The widest gap the body steps across, found by sweeping the physics.
    learned_gap_m : float, m
        The widest gap the frozen neuron fires for.
    gap_error : float
        (learned - true) / true gap.
    tolerance : float
        The config's ``adopt_tolerance``.
    within_tolerance : bool
        Whether ``gap_error`` is within ``tolerance``.
    test_widths_m : list of float, m
        The test gaps.
    test_approaches : list of int
        Approaches to each test gap.
    attempt_fraction, failure_fraction, crossed_fraction : list of float
        Per test gap: the fraction of approaches with a stride, with a foot in the gap,
        and across (NaN where none).
    failure_peak_gap_m : float, m
        The test gap with the most failures (NaN if none).
    widest_crossed_p50_m : float, m
        The widest test gap crossed in at least half its approaches.
    approaches_by_mm, attempts_by_mm, failures_by_mm : dict of str -> int
        The same counts keyed by the test gap in whole mm (scalars, for a sweep's table).
    learn_widths_m : list of float, m
        The learning gaps, in order.
    engine : str
        The engine that ran the brain.
    """

    neuron: str
    gaps: int
    trials: int
    attempts: int
    failures: int
    outcomes: dict
    v_th_start: float
    v_th_final: float
    v_th_trace: list
    boundary_k: float
    mark_radius_m: float
    true_stride_m: float
    learned_gap_m: float
    gap_error: float
    tolerance: float
    within_tolerance: bool
    test_widths_m: list
    test_approaches: list
    attempt_fraction: list
    failure_fraction: list
    crossed_fraction: list
    failure_peak_gap_m: float
    widest_crossed_p50_m: float
    approaches_by_mm: dict
    attempts_by_mm: dict
    failures_by_mm: dict
    learn_widths_m: list
    engine: str


class GapRobotExperiment(RecordsBody, Experiment):
    """The robot at a gap (``cx-bodysize gap-robot``): a passable neuron tuned by strides."""

    name = "gap_robot"
    config_type = GapRobotConfig
    title = (
        "beyond the paper: a gap the robot can step across, judged by parallax and learned "
        "by Eq. 3 from its strides (the paper's conclusion; the fly's gap climbing)"
    )
    order = 27
    docs_report = "robot_bridge.experiments.gap_robot_report"
    tables = {"strides": STRIDE_COLUMNS}
    summary_type = GapRobotSummary
    nwb = True
    #: The figures a sweep sums up.
    key_figures = ("gap_error", "learned_gap_m", "true_stride_m", "failure_peak_gap_m")

    def run(self, config: GapRobotConfig, seed: int, ctx: RunContext) -> Result:
        """Learn the passable neuron on random gaps, then test it frozen on a grid."""
        import time

        t0 = time.perf_counter()
        model = output_model(config, (PASSABLE,), gap_streams(seed)[2], ctx.engine)
        v_th_start = model.v_th[PASSABLE]
        env = GapEnv(config, phases=("learn", "test"))
        agent = BodySizeAgent(model)
        bar = ctx.bar(
            config.gaps + config.test_widths.size * config.test_repeats, "gap-robot", "gap"
        )
        log = ctx.table("strides", STRIDE_COLUMNS)
        record = Recorder(agent, log, _row, bar=bar, freeze_at_test=True)
        try:
            run_episode(env, agent, seed=seed, on_trial=record)
        finally:
            bar.close()
        rows, decisions = log.rows, record.decisions
        scene, widths = env.scene, env.learn_widths_m
        learn_rows = [r for r in rows if r["phase"] == "learn"]
        test_rows = [r for r in rows if r["phase"] == "test"]
        r_mark = scene.mark.radius_m
        true_gap = true_stride_m(scene)
        boundary_k = model.boundary_k()[PASSABLE]
        learned, _, _ = learned_gap(model, scene.mark, config.gap_max_m + 0.05, body=scene.body)
        error = (learned - true_gap) / true_gap
        curves = _curves(test_rows, config.test_widths)
        summary = GapRobotSummary(
            neuron=PASSABLE,
            gaps=config.gaps,
            trials=len(learn_rows),
            attempts=sum(bool(r["attempted"]) for r in learn_rows),
            failures=sum(r["success"] is False for r in learn_rows),
            outcomes={o.value: sum(r["outcome"] == o.value for r in learn_rows) for o in Outcome},
            v_th_start=v_th_start,
            v_th_final=model.v_th[PASSABLE],
            v_th_trace=[r["v_th"] for r in learn_rows],
            boundary_k=boundary_k,
            mark_radius_m=r_mark,
            true_stride_m=true_gap,
            learned_gap_m=learned,
            gap_error=error,
            tolerance=config.adopt_tolerance,
            within_tolerance=bool(abs(error) <= config.adopt_tolerance),
            test_widths_m=[float(w) for w in config.test_widths],
            **curves,
            learn_widths_m=widths.tolist(),
            engine=model.network.engine,
            wall_s=time.perf_counter() - t0,
        )
        n, dt_s = model.pb_params.n, model.pb_params.dt_ms / 1e3
        data = {
            "trial_rows": rows,
            "model": model,
            "decisions": decisions,
            "nwb": lambda: nwb_content(rows, decisions, n, dt_s, config.robot_body),
        }
        return Result(summary, _figures(summary), data, {"model.json": model.save})

    def headline(self, result: Result) -> str:
        """The learned largest gap against the true one."""
        s = result.summary
        return (
            f"gap-robot: learned largest gap {100 * s['learned_gap_m']:.1f} cm, true stride "
            f"{100 * s['true_stride_m']:.1f} cm ({100 * s['gap_error']:+.1f}%), V_th "
            f"{s['v_th_final']:.2f} mV; failures peak at {_cm(s['failure_peak_gap_m'])}"
        )

    def reproduce_runs(self) -> list[tuple[str, GapRobotConfig]]:
        """One run with the default settings."""
        return [("gap_robot", GapRobotConfig())]

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """The gap-robot section of ``reproduce``'s report, derived from the numbers."""
        s = results["gap_robot"].summary
        peak, p50 = s["failure_peak_gap_m"], s["widest_crossed_p50_m"]
        return [
            "## Beyond the paper: a gap the robot can step across",
            "",
            f"The passable neuron, {s['gaps']} gaps: V_th {s['v_th_final']:.2f} mV, learned "
            f"largest gap {100 * s['learned_gap_m']:.1f} cm against a true stride of "
            f"{100 * s['true_stride_m']:.1f} cm ({100 * s['gap_error']:+.1f}%); "
            f"{s['failures']} feet in the gap in {s['attempts']} strides.",
            "",
            f"Frozen: failed attempts peak at {_cm(peak)}; the widest gap crossed in at least "
            f"half the approaches is {_cm(p50)}.",
            "",
            "![attempts and failures against gap width](gap_robot/curves.png)",
            "",
        ]


#: The trials table's columns in an NWB file, with their meaning and unit.
NWB_TRIAL_COLUMNS = {
    "phase": "learn (Eq. 3 on) or test (frozen)",
    "gap_m": "width of the gap, m",
    "edge_margin_m": "how far short of the near edge the robot stood, m",
    "mark_distance_m": "true distance of the mark from the toes, m (ground truth, not used)",
    "alpha": "angle to the mark standing, from the camera's displacement, rad",
    "beta": "angle to the mark crouched, from the camera's displacement, rad",
    "k": "the PB network's decoded distance k = D/E (NaN out of range or without parallax)",
    "fired": "whether the passable neuron fired",
    "attempted": "whether the robot strode",
    "success": "1 if the foot landed on the far floor, 0 if in the gap, NaN without a stride",
    "outcome": "the Outcome of Eq. 3",
    "v_th": "V_th after the approach, mV",
}


def nwb_content(rows: list[dict], decisions: list, n: int, dt_s: float, body=None):
    """A gap-robot run for :func:`cx_bodysize.io.write_nwb`: one trial per approach
    (``NWB_TRIAL_COLUMNS``), the spikes of PB layers 1 and 2 and of the passable neuron (each
    decision's, in session time; resolved to the network's time step ``dt_s``, s), and V_th
    after each approach."""
    return robot_nwb(
        rows,
        decisions,
        NWB_TRIAL_COLUMNS,
        (PASSABLE,),
        n,
        dt_s,
        series={"V_th": ("v_th", "the passable neuron's threshold after each approach (Eq. 3)")},
        description="a simulated two-legged side-view {body} (robot_bridge.stride, pymunk) "
        "controlled by the cx_bodysize body-size model",
        body=body,
    )


def _cm(x: float) -> str:
    return "no gap (no failures)" if not math.isfinite(x) else f"{100 * x:.0f} cm"


def _curves(test_rows: list[dict], widths: np.ndarray) -> dict:
    """Per test width: approaches, attempt, failure and crossing fractions, and the same as
    counts keyed by the width in whole mm (scalars, so that a sweep's table keeps them)."""
    n, att, fail, cross = [], [], [], []
    for w in widths:
        rs = [r for r in test_rows if abs(r["gap_m"] - w) < 1e-9]
        n.append(len(rs))
        att.append(sum(bool(r["attempted"]) for r in rs))
        fail.append(sum(r["success"] is False for r in rs))
        cross.append(sum(r["success"] is True for r in rs))

    def frac(c):
        return [x / m if m else math.nan for x, m in zip(c, n, strict=True)]

    fail_f, cross_f = frac(fail), frac(cross)
    peak = float(widths[int(np.argmax(fail))]) if max(fail, default=0) > 0 else math.nan
    crossed = [float(w) for w, c in zip(widths, cross_f, strict=True) if c >= 0.5]

    def by_mm(c):
        return {f"{1000 * w:.0f}": int(x) for w, x in zip(widths, c, strict=True)}

    return {
        "test_approaches": n,
        "attempt_fraction": frac(att),
        "failure_fraction": fail_f,
        "crossed_fraction": cross_f,
        "failure_peak_gap_m": peak,
        "widest_crossed_p50_m": max(crossed) if crossed else math.nan,
        "approaches_by_mm": by_mm(n),
        "attempts_by_mm": by_mm(att),
        "failures_by_mm": by_mm(fail),
    }


def _figures(summary: dict) -> dict:
    from cx_bodysize.plotting import new_figure, plot_threshold

    def threshold():
        fig, ax = new_figure(figsize=(6, 3.2))
        plot_threshold(
            summary["v_th_trace"],
            ax=ax,
            v_th_start=summary["v_th_start"],
            label=f"passable: {summary['v_th_final']:.2f} mV",
        )
        ax.legend(fontsize=8)
        ax.set_title("V_th of the passable neuron over the learning gaps")
        return fig

    def curves():
        fig, ax = new_figure(figsize=(6, 3.4))
        w = 100 * np.asarray(summary["test_widths_m"])
        ax.plot(w, summary["attempt_fraction"], "o-", color="tab:blue", label="attempted")
        ax.plot(w, summary["failure_fraction"], "s-", color="tab:red", label="failed (foot in gap)")
        ax.axvline(100 * summary["true_stride_m"], color="k", ls="--", lw=1, label="true stride")
        if math.isfinite(summary["learned_gap_m"]):
            ax.axvline(
                100 * summary["learned_gap_m"], color="tab:green", lw=1, label="learned largest gap"
            )
        ax.set(xlabel="gap width (cm)", ylabel="fraction of approaches", ylim=(-0.03, 1.03))
        ax.legend(fontsize=8)
        ax.set_title("The frozen robot at gaps of each width")
        return fig

    return {"threshold": threshold, "curves": curves}


#: The registered experiment (entry point ``gap-robot`` of ``cx_bodysize.experiments``).
EXPERIMENT = register(GapRobotExperiment())


#: ``run_gap_robot(config=None, seed=0, out_dir=None, ...)``: run the gap crossing.
run_gap_robot = run_alias(
    EXPERIMENT,
    "run_gap_robot",
    "Run the robot's gap crossing (see :mod:`robot_bridge.experiments.gap_robot`).",
    seed="Seeds the gaps, the scene's noise, the exploration and the test grid.",
    writes="``strides.csv``, ``model.json``, the figures",
    returns="""The summary (:class:`GapRobotSummary`); in memory also ``result.model``, the
    trained :class:`~cx_bodysize.model.MultiOutputModel`.""",
)
