"""Reach within n steps: several output neurons, each tuned apart (beyond the paper).

The paper's conclusion proposes "multiple output neurons that can be separately tuned in
order to represent different aspects", for instance "the reachability of an object within
a given number of steps". Here one PB drives ``plan_steps + 1`` output neurons,
``steps0`` ... ``stepsN``; neuron ``steps{n}`` stands for "reachable after n steps". After
one parallax decision the robot walks the smallest n whose neuron fires and reaches
(:class:`~robot_bridge.loop.PlanLoop`); each neuron learns by Eq. 3 from the reaches it led
to, and from explorations that test its give-ups.

Protocol. ``balls`` balls as in the catch experiment (the same sequence for a seed), learned
with the plan; on the same balls a one-neuron model learns by the catch protocol, for
comparison. Both, frozen, then meet ``test_balls`` new balls (the same for both), and the
decisions each needs per ball are counted. A neuron's true boundary is the true reach plus
n steps of the walk as measured on this run (the mean length of the plan's steps); its
learned boundary is its decision boundary in k converted to metres through the body's own
k(d), as for the catch experiment.

The experiment ``plan`` (``cx-bodysize plan --plan-steps 3``) writes ``plan.csv`` (one row
per decision of the learning phase), ``model.json`` (the trained
:class:`~cx_bodysize.model.MultiOutputModel`), the figures ``thresholds.png``,
``boundaries.png`` and ``decisions.png``, and ``summary.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import param, renamed
from robot_bridge.agent import BodySizeAgent
from robot_bridge.experiments.catch import _k_curve, reach_of_boundary
from robot_bridge.experiments.common import (
    Recorder,
    RecordsBody,
    new_model,
    output_model,
    robot_nwb,
)
from robot_bridge.loop import PLAN_BASE_COLUMNS, plan_columns, plan_row
from robot_bridge.tasks.base import run_episode
from robot_bridge.tasks.catch import MAX_BALLS, CatchConfig, CatchEnv, catch_streams

__all__ = [
    "PlanConfig",
    "PlanExperiment",
    "PlanSummary",
    "EXPERIMENT",
    "neuron_names",
    "run_plan",
]


def neuron_names(plan_steps: int) -> tuple[str, ...]:
    """The output neurons of a plan of up to ``plan_steps`` steps: steps0 ... stepsN."""
    if isinstance(plan_steps, bool) or not isinstance(plan_steps, int) or plan_steps < 0:
        raise ValueError(f"plan_steps must be an integer >= 0, got plan_steps={plan_steps!r}")
    return tuple(f"steps{n}" for n in range(plan_steps + 1))


@renamed
@dataclass(frozen=True)
class PlanConfig(CatchConfig):
    """The n-step plan: the fields of :class:`CatchConfig`, and these.

    Attributes
    ----------
    tool_length_m, d_min_m, d_max_m, test_lo_m, test_hi_m, test_step_m, test_exclusion_m, switch_tool_length_m : float, m
        As in :class:`CatchConfig`.
    plasticity : PlasticityParams
        Eq. 3 for every neuron (``[config.plasticity]``). ``delta_v_th`` 0.1 mV, the
        catch's step until it was chosen again (docs/model.md, "Eq. 3's step"): at 0.05 mV
        the farthest neuron did not settle within the plan's learning balls
        (docs/multiple_outputs.md), so the plan keeps 0.1. ``explore_prob`` 0.25: an
        exploration replaces a plan step, so the plan explores less than the one-neuron
        loop; 0.5 left the last neurons learning slower on the tuning seeds 0-9, 0.1 and
        0.25 both held. ``v_th_init`` 0 mV.
    centroid_noise_px : float, px
        Camera noise on the ball's image centre.
    step_noise, frames_per_look, loop
        As in :class:`CatchConfig`.
    max_trials : int
        Decisions allowed in each phase (learning, and each test).
    switch_tool_at_ball : int
        Must be 0: the plan keeps one body.
    init_model : str
        A ``model.json`` of a :class:`~cx_bodysize.model.MultiOutputModel` with the plan's
        neurons, to go on training; empty for fresh neurons with V_th = 0.
    adopt_tolerance : float
        The tolerance of ``fraction_within_tolerance``: a neuron's learned boundary within
        this fraction of its true one.
    plan_steps : int, in [0, 100]
        The largest n: output neurons for n = 0, 1, ..., plan_steps steps (0 is the
        one-neuron protocol's question, with a plan that never walks).
    balls : int, in [1, 10000]
        Balls of the learning phase (default 40: the neurons learn one after another, as
        each becomes the smallest firing one for some balls; 20 and 30 balls left the
        last neuron short of its boundary on the tuning seeds 0-4).
    test_balls : int, in [1, 10000]
        Balls of the frozen test of both protocols.
    compare_single : bool
        Also train a one-neuron model by the catch protocol on the same balls and test it
        on the same test balls.
    """

    balls: int = param(40, ge=1, le=MAX_BALLS)
    plasticity: PlasticityParams = field(
        default_factory=partial(PlasticityParams, delta_v_th=0.1, explore_prob=0.25)
    )
    plan_steps: int = param(3, ge=0, le=100)
    test_balls: int = param(10, ge=1, le=MAX_BALLS)
    compare_single: bool = True

    def _check(self) -> None:
        super()._check()
        if self.switch_tool_at_ball:
            raise self.fail(
                "does not change the tool mid-run: give switch_tool_at_ball=0, got "
                f"switch_tool_at_ball={self.switch_tool_at_ball!r}"
            )


def _test_distances(seed: int, config: PlanConfig) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E57]))
    return rng.uniform(config.d_min_m, config.d_max_m, config.test_balls)


def _run_balls(env, agent, seed: int, options=None, on_trial=None) -> list[int]:
    """Run ``agent`` in ``env`` on its balls; return the decisions each ball took."""
    per_ball: list[int] = []

    def count(before: dict, after: dict) -> None:
        b = before["ball"]
        per_ball.extend([0] * (b + 1 - len(per_ball)))
        per_ball[b] += 1
        if on_trial is not None:
            on_trial(before, after)

    run_episode(env, agent, seed=seed, options=options, on_trial=count)
    balls = env.distances.size
    return per_ball + [0] * (balls - len(per_ball))


def _test_summary(per_ball: list[int], env) -> dict:
    caught = int(env.ball)
    return {
        "balls_caught": caught,
        "decisions": int(env.trial),
        "decisions_per_ball": float(np.mean(per_ball[:caught])) if caught else math.nan,
        "decisions_by_ball": per_ball,
    }


@dataclass(frozen=True, kw_only=True)
class PlanSummary(Summary):
    """The summary of a ``plan`` run (``summary.json``), besides the run's fields. Per-neuron
    values are dicts by neuron name (``steps0`` ... ``stepsN``).

    Attributes
    ----------
    tool_length_m : float, m
        The robot's tool.
    plan_steps : int
        The largest n of a neuron "reachable after n steps".
    neurons : list of str
        The output neurons, ``steps0`` first.
    steps : list of int
        Each neuron's n.
    balls, balls_caught : int
        Balls presented and taken in the learning phase.
    trials : int
        Decisions made in the learning phase.
    attempts : int
        Reaches made in the learning phase.
    step_length_m : float, m
        The mean length of the plan's steps, as walked in this run.
    step_length_nominal_m : float, m
        The walk's nominal step.
    true_reach_m : float, m
        The body's reach (0 steps), found by sweeping the physics.
    v_th_start, v_th_final : dict of str -> float, mV
        Each neuron's V_th before and after learning.
    v_th_trace : dict of str -> list of float, mV
        Each neuron's V_th after each decision.
    boundary_k : dict of str -> float
        Each neuron's decision boundary in k = D/E.
    true_boundary_m : dict of str -> float, m
        Each neuron's true boundary: the true reach plus n steps of ``step_length_m``.
    learned_boundary_m : dict of str -> float, m
        Each neuron's ``boundary_k`` as a distance from the toes (the body's k(d)).
    boundary_error : dict of str -> float
        (learned - true) / true boundary, by neuron.
    max_abs_boundary_error : float
        The largest absolute ``boundary_error``.
    tolerance : float
        The config's ``adopt_tolerance``.
    fraction_within_tolerance : float, in [0, 1]
        Fraction of the neurons whose ``boundary_error`` is within ``tolerance``.
    boundaries_ordered : bool
        Whether the learned boundaries grow with n.
    outcomes : dict of str -> dict of str -> int
        By neuron, its decisions by Eq. 3 outcome.
    learn_decisions_by_ball : list of int
        Decisions the plan made on each ball while learning.
    test : dict
        The frozen plan on the test balls: ``balls_caught``, ``decisions``,
        ``decisions_per_ball`` (over the balls caught) and ``decisions_by_ball``.
    test_decisions_per_ball : float
        ``test["decisions_per_ball"]``.
    single : dict or None
        The one-neuron catch protocol on the same balls (``compare_single``): its final V_th
        (mV), its learning phase's balls and decisions, and its ``test`` as above; None
        without.
    single_test_decisions_per_ball : float or None
        ``single["test"]["decisions_per_ball"]``.
    ball_distances_m, test_distances_m : list of float, m
        The learning and the test balls' distances from the toes.
    engine : str
        The engine that ran the brain.
    learn_wall_s : float, s
        Wall time of the learning phase.
    """

    tool_length_m: float
    plan_steps: int
    neurons: list
    steps: list
    balls: int
    balls_caught: int
    trials: int
    attempts: int
    step_length_m: float
    step_length_nominal_m: float
    true_reach_m: float
    v_th_start: dict
    v_th_final: dict
    v_th_trace: dict
    boundary_k: dict
    true_boundary_m: dict
    learned_boundary_m: dict
    boundary_error: dict
    max_abs_boundary_error: float
    tolerance: float
    fraction_within_tolerance: float
    boundaries_ordered: bool
    outcomes: dict
    learn_decisions_by_ball: list
    test: dict
    test_decisions_per_ball: float
    single: dict | None
    single_test_decisions_per_ball: float | None
    ball_distances_m: list
    test_distances_m: list
    engine: str
    learn_wall_s: float


class PlanExperiment(RecordsBody, Experiment):
    """Reach within n steps (``cx-bodysize plan``): several output neurons tuned apart."""

    name = "plan"
    config_type = PlanConfig
    title = (
        "beyond the paper: output neurons for reach within n steps, each tuned apart by "
        "Eq. 3 (the paper's conclusion)"
    )
    order = 25
    docs_report = "robot_bridge.experiments.plan_report"
    tables = {"plan": PLAN_BASE_COLUMNS}
    summary_type = PlanSummary
    nwb = True
    #: The figures a sweep sums up.
    key_figures = (
        "max_abs_boundary_error",
        "fraction_within_tolerance",
        "test_decisions_per_ball",
        "single_test_decisions_per_ball",
    )

    def run(self, config: PlanConfig, seed: int, ctx: RunContext) -> Result:
        """Learn the plan's neurons, learn one neuron on the same balls, test both frozen."""
        import time

        t0 = time.perf_counter()
        names = neuron_names(config.plan_steps)
        steps = tuple(range(config.plan_steps + 1))
        _, model_ss = catch_streams(seed)
        model = output_model(config, names, model_ss, ctx.engine)
        v_th_start = dict(model.v_th)
        near = config.loop.near_ball_px
        env = CatchEnv(config, steps=steps)
        agent = BodySizeAgent(model, near_px=near)
        bar = ctx.bar(config.balls, f"plan ({config.label}, n <= {config.plan_steps})", "ball")

        def row(before: dict, record: dict, after: dict) -> dict:
            return {
                **plan_row(before, record, after, names),
                "tool_length_m": after["tool_length_m"],
            }

        log = ctx.table("plan", plan_columns(names))
        record = Recorder(agent, log, row, bar=bar, per="ball")
        try:
            learn_by_ball = _run_balls(env, agent, seed, on_trial=record)
        finally:
            bar.close()
        rows, decisions = log.rows, record.decisions
        scene = env.scene
        distances = env.distances
        nominal = scene.behaviour.step_length_m
        walked = [(r["plan_steps"], r["walked_m"]) for r in rows if r["plan_steps"]]
        steps_walked = sum(n for n, _ in walked)
        walked_m = 0.0
        for _, w in walked:
            walked_m += w
        step_m = walked_m / steps_walked if steps_walked else nominal
        true_reach = scene.true_reach_m()
        grid, _, k_measured = _k_curve(
            config.tool_length_m,
            config.test_lo_m,
            config.test_hi_m,
            config.test_step_m,
            scene.body,
        )
        boundary_k = model.boundary_k()
        true_b = {n: true_reach + s * step_m for n, s in zip(names, steps, strict=True)}
        learned_b = {n: reach_of_boundary(boundary_k[n], grid, k_measured) for n in names}
        error = {n: (learned_b[n] - true_b[n]) / true_b[n] for n in names}
        learn_wall = time.perf_counter() - t0

        test_d = _test_distances(seed, config)
        test_ss, single_ss = np.random.SeedSequence([int(seed), 0x7E57, 1]).spawn(2)
        test = {"distances": test_d, "scene_seed": test_ss}
        frozen = CatchEnv(config, steps=steps)
        plan_by_ball = _run_balls(frozen, BodySizeAgent(model, learn=False), seed, test)
        plan_test = _test_summary(plan_by_ball, frozen)
        single = None
        if config.compare_single:
            # The one-neuron protocol (catch) on the same balls and the same scene noise.
            one = new_model(config, model_ss, ctx.engine)
            learner = CatchEnv(config, steps=(0,))
            single_by_ball = _run_balls(learner, BodySizeAgent(one, near_px=near), seed)
            tester = CatchEnv(config, steps=(0,))
            single_test = _run_balls(
                tester, BodySizeAgent(one, learn=False, near_px=near), seed, test
            )
            single = {
                "v_th_final": one.v_th,
                "learn_balls_caught": int(learner.ball),
                "learn_decisions": int(learner.trial),
                "learn_decisions_by_ball": single_by_ball,
                "test": _test_summary(single_test, tester),
            }
        tol = config.adopt_tolerance
        summary = PlanSummary(
            tool_length_m=config.tool_length_m,
            plan_steps=config.plan_steps,
            neurons=list(names),
            steps=list(steps),
            balls=config.balls,
            balls_caught=env.ball,
            trials=env.trial,
            attempts=sum(bool(r["attempted"]) for r in rows),
            step_length_m=step_m,
            step_length_nominal_m=nominal,
            true_reach_m=true_reach,
            v_th_start=v_th_start,
            v_th_final=dict(model.v_th),
            v_th_trace={n: [r[f"v_th_{n}"] for r in rows] for n in names},
            boundary_k=boundary_k,
            true_boundary_m=true_b,
            learned_boundary_m=learned_b,
            boundary_error=error,
            max_abs_boundary_error=max(abs(e) for e in error.values()),
            tolerance=tol,
            fraction_within_tolerance=float(np.mean([abs(e) <= tol for e in error.values()])),
            boundaries_ordered=bool(
                all(
                    learned_b[a] <= learned_b[b] for a, b in zip(names[:-1], names[1:], strict=True)
                )
            ),
            outcomes={
                n: {
                    o: sum(r["neuron"] == n and r["outcome"] == o for r in rows)
                    for o in sorted({str(r["outcome"]) for r in rows if r["neuron"] == n})
                }
                for n in names
            },
            learn_decisions_by_ball=learn_by_ball,
            test=plan_test,
            test_decisions_per_ball=plan_test["decisions_per_ball"],
            single=single,
            single_test_decisions_per_ball=(
                None if single is None else single["test"]["decisions_per_ball"]
            ),
            ball_distances_m=distances.tolist(),
            test_distances_m=test_d.tolist(),
            engine=model.network.engine,
            learn_wall_s=learn_wall,
        )
        figures = _figures(summary)
        n, dt_s = model.pb_params.n, model.pb_params.dt_ms / 1e3
        data = {
            "trial_rows": rows,
            "model": model,
            "decisions": decisions,
            "nwb": lambda: nwb_content(rows, decisions, names, n, dt_s, config.robot_body),
        }
        return Result(summary, figures, data, {"model.json": model.save})

    def headline(self, result: Result) -> str:
        """The boundaries learned against the true ones, and the decisions per test ball."""
        s = result.summary
        parts = ", ".join(
            f"n={k}: {s['learned_boundary_m'][n]:.3f}/{s['true_boundary_m'][n]:.3f} m"
            for n, k in zip(s["neurons"], s["steps"], strict=True)
        )
        single = s["single_test_decisions_per_ball"]
        return (
            f"plan ({s['tool_length_m'] * 100:.0f} cm tool): learned/true boundary {parts}; "
            f"test decisions per ball {s['test_decisions_per_ball']:.1f}"
            + ("" if single is None else f" (one neuron: {single:.1f})")
        )

    #: Short names of config flags (every scalar field has ``--field-name``).
    flag_aliases = {"tool_length_m": ("--tool-length",), "centroid_noise_px": ("--noise-px",)}

    def reproduce_runs(self) -> list[tuple[str, PlanConfig]]:
        """With the 12 cm tool, neurons for 0-3 steps."""
        return [("plan", PlanConfig())]

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """The plan section of ``reproduce``'s report, its sentences derived from the numbers."""
        s = results["plan"].summary
        lines = [
            "## Beyond the paper: reach within n steps (several output neurons)",
            "",
            f"{s['plan_steps'] + 1} output neurons on one PB, neuron n for a reach after n steps "
            f"(a step measured at {100 * s['step_length_m']:.2f} cm), with the "
            f"{100 * s['tool_length_m']:.0f} cm tool, {s['balls']} balls.",
            "",
            "| neuron | V_th (mV) | learned boundary (m) | true boundary (m) | error |",
            "| --- | --- | --- | --- | --- |",
        ]
        for n in s["neurons"]:
            lines.append(
                f"| {n} | {s['v_th_final'][n]:.2f} | {s['learned_boundary_m'][n]:.3f} | "
                f"{s['true_boundary_m'][n]:.3f} | {100 * s['boundary_error'][n]:+.1f}% |"
            )
        single = s["single_test_decisions_per_ball"]
        lines += [
            "",
            f"Frozen, on {len(s['test_distances_m'])} new balls: "
            f"{s['test_decisions_per_ball']:.1f} decisions per ball with the plan"
            + (
                ""
                if single is None
                else f", {single:.1f} with one neuron on the same balls "
                f"({'fewer' if s['test_decisions_per_ball'] < single else 'not fewer'} with the plan)"
            )
            + ".",
            "",
            "![the thresholds over trials](plan/thresholds.png)",
            "",
        ]
        return lines


def nwb_content(rows: list[dict], decisions: list, names, n: int, dt_s: float, body=None):
    """A plan run for :func:`cx_bodysize.io.write_nwb`: one trial per decision of the
    learning phase, the spikes of PB layers 1 and 2 and of every output neuron (resolved to
    the network's time step ``dt_s``, s), and each neuron's V_th after each trial."""
    from robot_bridge.experiments.catch import NWB_TRIAL_COLUMNS

    columns = {
        c: NWB_TRIAL_COLUMNS[c]
        for c in ("ball", "distance_m", "alpha", "beta", "k", "attempted", "success", "outcome")
    }
    columns.update(
        neuron="the output neuron acted on (empty when none fired and none was explored)",
        plan_steps="steps walked before the reach",
        walked_m="distance walked before the reach, m",
        explore="whether the reach tested a silent neuron (exploration)",
        **{f"fired_{m}": f"whether output neuron {m} fired" for m in names},
        **{f"v_th_{m}": f"V_th of {m} after the trial, mV" for m in names},
    )
    return robot_nwb(
        rows,
        decisions,
        columns,
        names,
        n,
        dt_s,
        series={
            f"V_th_{m}": (f"v_th_{m}", f"output neuron {m}'s threshold after each trial (Eq. 3)")
            for m in names
        },
        description="a simulated {body} (robot_bridge, pymunk) controlled by the "
        "cx_bodysize body-size model with several output neurons",
        body=body,
    )


def _figures(summary: dict) -> dict:
    from cx_bodysize.plotting import new_figure, plot_threshold

    def thresholds():
        fig, ax = new_figure(figsize=(6, 3.4))
        for j, (n, k) in enumerate(zip(summary["neurons"], summary["steps"], strict=True)):
            plot_threshold(
                summary["v_th_trace"][n],
                ax=ax,
                v_th_start=summary["v_th_start"][n],
                color=f"C{j}",
                label=f"n = {k} steps: {summary['v_th_final'][n]:.2f} mV",
            )
        ax.legend(fontsize=8)
        ax.set_title("V_th of each output neuron over the plan's decisions")
        return fig

    def boundaries():
        fig, ax = new_figure(figsize=(5, 3.2))
        ks = summary["steps"]
        ax.plot(
            ks,
            [summary["true_boundary_m"][n] for n in summary["neurons"]],
            "k--o",
            label="true: reach + n measured steps",
        )
        ax.plot(
            ks,
            [summary["learned_boundary_m"][n] for n in summary["neurons"]],
            "o-",
            color="tab:green",
            label="learned",
        )
        ax.set(xlabel="steps n", ylabel="boundary from the toes (m)", xticks=ks)
        ax.legend(fontsize=8)
        ax.set_title("Each neuron's boundary")
        return fig

    def decisions():
        fig, ax = new_figure(figsize=(6, 3.2))
        test = summary["test"]["decisions_by_ball"]
        x = np.arange(1, len(test) + 1)
        ax.plot(x, test, "o-", color="tab:green", label="plan, frozen")
        if summary["single"] is not None:
            ax.plot(
                x,
                summary["single"]["test"]["decisions_by_ball"],
                "s-",
                color="tab:grey",
                label="one neuron, frozen",
            )
        ax.set(xlabel="test ball", ylabel="decisions")
        ax.legend(fontsize=8)
        ax.set_title("Decisions per ball after learning")
        return fig

    return {"thresholds": thresholds, "boundaries": boundaries, "decisions": decisions}


#: The registered experiment (entry point ``plan`` of ``cx_bodysize.experiments``).
EXPERIMENT = register(PlanExperiment())


#: ``run_plan(config=None, seed=0, out_dir=None, ...)``: run the n-step plan.
run_plan = run_alias(
    EXPERIMENT,
    "run_plan",
    "Run the n-step plan experiment (see :mod:`robot_bridge.experiments.plan`).",
    seed="Seeds the balls (those of the catch for the seed), the scene's noise and the "
    "exploration.",
    writes="``plan.csv``, ``model.json``, the figures",
    returns="""The summary (:class:`PlanSummary`); in memory also ``result.model``, the
    trained :class:`~cx_bodysize.model.MultiOutputModel`.""",
)
