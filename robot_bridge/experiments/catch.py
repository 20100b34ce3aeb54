"""Catch trials: the robot learns which balls it can reach (paper Fig. 5, 7, 8).

Protocol (paper Section IV, Fig. 5). Ten balls appear one after another at random
distances (0.4 to 1.5 m from the toes); the robot approaches, decides by parallax,
attempts or gives up, and learns V_th by Eq. 3 from what its camera sees. A caught ball
is replaced by the next one, placed from wherever the robot stands. The ball sequence is
drawn from its own random stream, so the same seed gives the same balls with and without
the tool, as in the paper.

After learning, the frozen model is tested on a grid of distances from 0.1 to 0.8 m:
``test_accuracy`` is the fraction of right reach/no-reach decisions, leaving out
+/- 2 cm around the true reach.

The experiment ``catch`` (:class:`CatchExperiment`, ``cx-bodysize catch``) writes
``trials.csv`` (appended and flushed trial by trial), ``model.json`` (the trained model),
the figures ``threshold.png``, ``events.png``, ``test.png``, ``decision_raster.png`` and,
last, ``summary.json``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.geometry import parallax_ratio
from cx_bodysize.model import BodySizeModel
from robot_bridge.agent import BodySizeAgent
from robot_bridge.bodies import DEFAULT_BODY, load_body
from robot_bridge.experiments.common import (
    PAPER,
    Recorder,
    RecordsBody,
    ToolFlags,
    first_within,
    new_model,
    paper_figures,
    robot_nwb,
)
from robot_bridge.loop import TRIAL_COLUMNS, catch_row
from robot_bridge.scene import CatchScene, scene_class
from robot_bridge.tasks.base import network_angles, run_episode
from robot_bridge.tasks.catch import CatchConfig, CatchEnv, ball_sequence, catch_streams

__all__ = [
    "ADOPTION",
    "NWB_TRIAL_COLUMNS",
    "nwb_content",
    "CatchConfig",
    "CatchExperiment",
    "CatchSummary",
    "EXPERIMENT",
    "PAPER",
    "ball_sequence",
    "evaluate_model",
    "run_catch",
]


@functools.lru_cache(maxsize=16)
def _k_curve(
    tool_length_m: float, lo_m: float, hi_m: float, step_m: float, body=DEFAULT_BODY
) -> tuple:
    """The distance grid, the network's angles and Eq. 1's k measured through a noise-free
    camera at each distance: the body's own k(d), from its geometry only."""
    grid = np.arange(lo_m, hi_m + 1e-9, step_m)
    scene = scene_class(body)(tool_length_m, float(grid[0]), seed=0, step_noise=0.0, body=body)
    angles, k_measured = [], np.full(grid.size, np.nan)
    for i, d in enumerate(grid):
        scene.place_ball(float(d))
        angles.append(network_angles(*scene.acquire_parallax()[:2]))
        if angles[-1] is not None:
            k_measured[i] = parallax_ratio(*angles[-1])
    return grid, tuple(angles), k_measured


def reach_of_boundary(boundary_k: float, grid: np.ndarray, k_measured: np.ndarray) -> float:
    """A decision boundary in k = D/E as a distance from the toes (m), through a body's k(d).

    k(d) wobbles by a few hundredths (the head tracks the ball), so it is made
    non-decreasing, from its lowest point on, before it is inverted. 0 if the boundary lies below the nearest
    distance, inf beyond the farthest.
    """
    ok = np.isfinite(k_measured)
    k_ok, d_ok = k_measured[ok], grid[ok]
    # Near the feet the ball can lie close to the line of the camera's displacement, where
    # the angles vanish and k shoots up (ROBOTIS OP3 at 0.1 m): the curve is read from its
    # lowest k on (for Darwin-OP2 that is the grid's first point, so nothing changes).
    start = int(np.argmin(k_ok))
    kd, dd = np.maximum.accumulate(k_ok[start:]), d_ok[start:]
    if not math.isfinite(boundary_k) or boundary_k < kd[0]:
        return 0.0
    if boundary_k >= kd[-1]:
        return math.inf
    return float(np.interp(boundary_k, kd, dd))


def evaluate_model(
    model: BodySizeModel,
    config: CatchConfig,
    true_reach_m: float,
    tool_length_m: float | None = None,
) -> dict:
    """Test a frozen model on the distance grid; find its learned reach in metres.

    Each grid distance is measured through the camera (a noise-free scene of the body with
    ``tool_length_m``, default ``config.tool_length_m``); all the decisions are made in one
    batched network run with the model's V_th.
    """
    tool = config.tool_length_m if tool_length_m is None else tool_length_m
    grid, angles, k_measured = _k_curve(
        tool, config.test_lo_m, config.test_hi_m, config.test_step_m, config.robot_body
    )
    usable = np.array([a is not None for a in angles])
    fired = np.zeros(grid.size, dtype=bool)  # no parallax: no decision to reach
    if usable.any():
        ab = np.array([a for a in angles if a is not None])
        fired[usable] = model.fires_batch(ab[:, 0], ab[:, 1])
    reachable = grid <= true_reach_m
    keep = np.abs(grid - true_reach_m) > config.test_exclusion_m
    accuracy = float(np.mean(fired[keep] == reachable[keep]))
    boundary_k = model.boundary_k()
    return {
        "grid_m": grid,
        "fired": fired,
        "reachable": reachable,
        "usable": usable,
        "test_accuracy": accuracy,
        "learned_reach_m": reach_of_boundary(boundary_k, grid, k_measured),
        "learned_reach_k": boundary_k,
        "k_measured": k_measured,
    }


def _adoption(
    model: BodySizeModel,
    config: CatchConfig,
    trace_after: list[float],
    attempted_after: list[bool],
    true_after: float,
) -> dict:
    """The learned reach of the new body after each trial since the tool changed."""
    grid, _, k_measured = _k_curve(
        config.switch_tool_length_m,
        config.test_lo_m,
        config.test_hi_m,
        config.test_step_m,
        config.robot_body,
    )
    reach_at = {
        v: reach_of_boundary(model.boundary_k(v), grid, k_measured)
        for v in sorted(set(trace_after))
    }
    reach = [reach_at[v] for v in trace_after]
    first = first_within(reach, true_after, config.adopt_tolerance)
    return {
        "learned_reach_after_m": reach,
        "trials_to_adopt": first,
        "attempts_to_adopt": None
        if first is None
        else sum(bool(a) for a in attempted_after[:first]),
        "adopted_at_end": first_within(reach[-1:], true_after, config.adopt_tolerance) is not None,
    }


#: The trials table's columns in an NWB file, with their meaning and unit.
NWB_TRIAL_COLUMNS = {
    "ball": "the ball (0-based, in order of appearance)",
    "distance_m": "true distance of the ball from the toes, m (ground truth, not used by the model)",
    "alpha": "angle to the ball standing, from the camera's displacement, rad",
    "beta": "angle to the ball crouched, from the camera's displacement, rad",
    "k": "the PB network's decoded distance k = D/E (NaN out of range)",
    "fired": "whether the decision neuron fired",
    "attempted": "whether a catch was attempted",
    "success": "1 if the attempt took the ball, 0 if not, NaN without an attempt",
    "outcome": "the Outcome of Eq. 3",
    "v_th": "V_th after the trial, mV",
}


def nwb_content(rows: list[dict], decisions: list, n: int, dt_s: float, body=None):
    """A catch run for :func:`cx_bodysize.io.write_nwb`: one trial per decision
    (``NWB_TRIAL_COLUMNS``), the spikes of PB layers 1 and 2 and of the decision neuron
    (each decision's, in session time: the scene time of the decision plus the network's
    time; resolved to the network's time step ``dt_s``, s), and V_th after each trial."""
    return robot_nwb(
        rows,
        decisions,
        NWB_TRIAL_COLUMNS,
        ("decision",),
        n,
        dt_s,
        series={"V_th": ("v_th", "the decision neuron's threshold after each trial (Eq. 3)")},
        description="a simulated {body} (robot_bridge, pymunk) controlled by the "
        "cx_bodysize body-size model",
        body=body,
    )


def _last_change(trace: list[float], start: float) -> int:
    """The trial (1-based) after which V_th last changed; 0 if it never did."""
    v = [start, *trace]
    changes = [i for i in range(1, len(v)) if abs(v[i] - v[i - 1]) > 1e-12]
    return changes[-1] if changes else 0


@dataclass(frozen=True, kw_only=True)
class CatchSummary(Summary):
    """The summary of a ``catch`` run (``summary.json``), besides the run's fields.

    Attributes
    ----------
    tool_length_m : float, m
        The tool at the end of the run (after a switch, the new one).
    tool_length_start_m : float, m
        The tool the run started with.
    balls : int
        Balls presented.
    balls_caught : int
        Balls taken.
    trials : int
        Decisions made (a trial is one decision on one ball, ``trials.csv``).
    attempts : int
        Catch attempts (the paper's trials): decisions that fired, and exploratory ones.
    v_th_start, v_th_final : float, mV
        V_th before the first trial and after the last.
    v_th_trace : list of float, mV
        V_th after each trial.
    last_change_trial : int
        The trial (1-based) after which V_th last changed (0: never).
    learned_reach_k : float
        The frozen model's decision boundary in k = D/E.
    learned_reach_m : float, m
        ``learned_reach_k`` as a distance from the toes, through the body's measured k(d)
        on the test grid.
    true_reach_m : float, m
        The body's reach, found by sweeping the physics (never given to learning).
    learned_reach_error : float
        (learned - true) / true reach.
    test_accuracy : float, in [0, 1]
        Fraction of the test grid decided right (the band around the true reach left out).
    ball_distances_m : list of float, m
        Each ball's distance from the toes when it appeared.
    outcomes : dict of str -> int
        Trials by Eq. 3 outcome (``cx_bodysize.Outcome`` values).
    paper : dict
        The paper's figures for this tool (V_th, reach, the figure's number).
    switch : dict or None
        With ``switch_tool_at_ball``: when the tool changed, the tool and true reach before
        and after (m), V_th at the switch (mV), the learned reach after each trial since
        (m), and the trials and attempts it took to adopt the new reach; None without.
    trials_to_adopt, attempts_to_adopt : int or None
        The trials and attempts after the switch until the learned reach came within
        ``adopt_tolerance`` of the new true reach (None: no switch, or never).
    engine : str
        The engine that ran the brain.
    learn_wall_s : float, s
        Wall time of the learning phase.
    """

    tool_length_m: float
    tool_length_start_m: float
    balls: int
    balls_caught: int
    trials: int
    attempts: int
    v_th_start: float
    v_th_trace: list
    v_th_final: float
    last_change_trial: int
    learned_reach_k: float
    learned_reach_m: float
    true_reach_m: float
    learned_reach_error: float
    test_accuracy: float
    ball_distances_m: list
    outcomes: dict
    paper: dict
    switch: dict | None
    trials_to_adopt: int | None
    attempts_to_adopt: int | None
    engine: str
    learn_wall_s: float


class CatchExperiment(ToolFlags, RecordsBody, Experiment):
    """Catch trials with one body (``cx-bodysize catch``): learn the reach, then test it."""

    name = "catch"
    config_type = CatchConfig
    title = (
        "catch trials: learn the reach with and without the 12 cm tool (Fig. 5b, 8b; Fig. 5a, 8a)"
    )
    order = 20
    docs_report = "robot_bridge.experiments.catch_report"
    tables = {"trials": TRIAL_COLUMNS}
    summary_type = CatchSummary
    #: The figures a sweep sums up.
    key_figures = ("learned_reach_error", "v_th_final", "trials", "test_accuracy")
    nwb = True

    def run(self, config: CatchConfig, seed: int, ctx: RunContext) -> Result:
        """Run the catch-trial protocol of Fig. 5 (with the tool) or Fig. 8 (without).

        ``ctx.inputs`` may hold ``model`` (a :class:`BodySizeModel` to go on training),
        ``animate`` (True: also write ``trial.gif``, one trial in side view) and
        ``loop_params`` (a :class:`~robot_bridge.loop.LoopParams` replacing ``config.loop``).
        """
        import time

        t0 = time.perf_counter()
        _, model_ss = catch_streams(seed)
        model = ctx.inputs.get("model")
        if model is None and config.init_model:
            model = BodySizeModel.load(config.init_model, engine=ctx.engine)
        if model is None:
            model = new_model(config, model_ss, ctx.engine)
        v_th_start = model.v_th
        loop_params = ctx.inputs.get("loop_params")
        env = CatchEnv(config if loop_params is None else replace(config, loop=loop_params))
        agent = BodySizeAgent(model, near_px=env.config.loop.near_ball_px)
        bar = ctx.bar(config.balls, f"catch ({config.label})", "ball")
        switch = None

        def at_switch(before: dict, after: dict) -> None:
            nonlocal switch
            if "switch" in after:
                switch = {**after["switch"], "v_th_at_switch": model.v_th}

        log = ctx.table("trials", TRIAL_COLUMNS)
        record = Recorder(agent, log, catch_row, bar=bar, per="ball", then=at_switch)
        try:
            trials = run_episode(env, agent, seed=seed, on_trial=record)
        finally:
            bar.close()
        scene = env.scene
        distances = env.distances
        learn_wall = time.perf_counter() - t0
        rows, decisions = log.rows, record.decisions
        true_reach = scene.true_reach_m()
        test = evaluate_model(model, config, true_reach, scene.params.tool_length_m)
        trace = [r["v_th"] for r in rows]
        if switch is not None:
            switch["true_reach_after_m"] = true_reach
            after = rows[switch["at_trial"] :]
            attempted = [r["attempted"] for r in after]
            switch.update(
                _adoption(model, config, trace[switch["at_trial"] :], attempted, true_reach)
            )
        summary = CatchSummary(
            tool_length_m=scene.params.tool_length_m,
            tool_length_start_m=config.tool_length_m,
            balls=config.balls,
            balls_caught=env.ball,
            trials=trials,
            attempts=sum(bool(r["attempted"]) for r in rows),
            v_th_start=v_th_start,
            v_th_trace=trace,
            v_th_final=model.v_th,
            last_change_trial=_last_change(trace, v_th_start),
            learned_reach_k=test["learned_reach_k"],
            learned_reach_m=test["learned_reach_m"],
            true_reach_m=true_reach,
            learned_reach_error=(test["learned_reach_m"] - true_reach) / true_reach,
            test_accuracy=test["test_accuracy"],
            ball_distances_m=distances.tolist(),
            outcomes={
                o: sum(r["outcome"] == o for r in rows)
                for o in sorted({str(r["outcome"]) for r in rows})
            },
            paper=paper_figures(scene.params.tool_length_m),
            switch=switch,
            trials_to_adopt=None if switch is None else switch["trials_to_adopt"],
            attempts_to_adopt=None if switch is None else switch["attempts_to_adopt"],
            engine=model.network.engine,
            learn_wall_s=learn_wall,
        )
        figures = _figures(summary, rows, test, model, agent.last_decision)
        files = {"model.json": model.save}
        if ctx.inputs.get("animate"):
            files["trial.gif"] = lambda path: _animate(config, seed, path)
        n, dt_s = model.pb_params.n, model.pb_params.dt_ms / 1e3
        data = {
            "trial_rows": rows,
            "test": test,
            "model": model,
            "decisions": decisions,
            "nwb": lambda: nwb_content(rows, decisions, n, dt_s, config.robot_body),
        }
        return Result(summary, figures, data, files)

    def headline(self, result: Result) -> str:
        """Balls, trials, V_th and the learned against the true reach."""
        s = result.summary
        return (
            f"catch ({s['tool_length_m'] * 100:.0f} cm tool): {s['balls_caught']}/{s['balls']} balls "
            f"in {s['trials']} trials; V_th {s['v_th_final']:.2f} mV (paper {s['paper']['v_th_final']}); "
            f"learned reach {s['learned_reach_m']:.3f} m, true {s['true_reach_m']:.3f} m; "
            f"test accuracy {s['test_accuracy']:.2f}"
        )

    #: Short names of config flags (every scalar field has ``--field-name``).
    flag_aliases = {"tool_length_m": ("--tool-length",), "centroid_noise_px": ("--noise-px",)}

    def add_arguments(self, parser) -> None:
        """``--tool/--no-tool`` (:class:`~robot_bridge.experiments.common.ToolFlags`) and
        ``--animate``."""
        from argparse import SUPPRESS

        super().add_arguments(parser)
        parser.add_argument(
            "--animate",
            action="store_true",
            default=SUPPRESS,
            help="also write trial.gif, one catch attempt in side view",
        )

    def reproduce_runs(self) -> list[tuple[str, CatchConfig]]:
        """With the 12 cm tool and without it (the same balls), and tool adoption: ten balls
        without the tool, then fifteen with it."""
        from robot_bridge.bodies import DEFAULT_BODY, body_names

        others = [
            (f"catch_{body}_{label}", CatchConfig(tool_length_m=tool, body=body))
            for body in body_names()
            if body != DEFAULT_BODY
            for label, tool in (("tool", 0.12), ("no_tool", 0.0))
        ]
        return [
            ("catch_tool", CatchConfig(tool_length_m=0.12)),
            ("catch_no_tool", CatchConfig(tool_length_m=0.0)),
            ("catch_adoption", ADOPTION),
            *others,
        ]

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """The catch section of ``reproduce``'s report, its sentences derived from the numbers."""
        from cx_bodysize.plotting import new_figure, plot_threshold, save_figure

        t, n = results["catch_tool"].summary, results["catch_no_tool"].summary
        fig, ax = new_figure(figsize=(5.5, 3.4))
        for s, color in ((t, "tab:blue"), (n, "tab:orange")):
            plot_threshold(
                s["v_th_trace"],
                ax=ax,
                v_th_start=s["v_th_start"],
                color=color,
                label=f"{s['tool_length_m'] * 100:.0f} cm tool: {s['v_th_final']:.2f} mV",
            )
            ax.axhline(s["paper"]["v_th_final"], color=color, ls=":", lw=0.8)
        ax.legend(fontsize=8)
        ax.set_title("V_th with and without the tool (dotted: the paper's values)")
        save_figure(fig, out / "threshold_tool_vs_no_tool.png")

        def row(name, key, fmt, paper_key=None):
            pt = t["paper"].get(paper_key, "-") if paper_key else "-"
            pn = n["paper"].get(paper_key, "-") if paper_key else "-"
            return f"| {name} | {fmt.format(t[key])} | {pt} | {fmt.format(n[key])} | {pn} |"

        order = (
            "larger"
            if n["v_th_final"] > t["v_th_final"]
            else ("equal" if n["v_th_final"] == t["v_th_final"] else "smaller")
        )
        paper_order = (
            "larger" if PAPER["no_tool"]["v_th_final"] > PAPER["tool"]["v_th_final"] else "smaller"
        )
        agrees = "as in the paper" if order == paper_order else "unlike the paper"
        return [
            "## Catch trials (Section IV, Fig. 5 and 8)",
            "",
            "| figure | ours, with the tool | paper, tool (Fig. 5) | ours, no tool | paper, no tool (Fig. 8) |",
            "| --- | --- | --- | --- | --- |",
            row("balls caught", "balls_caught", "{}", "balls"),
            row("catching attempts (the paper's trials)", "attempts", "{}", "trials"),
            row("parallax decisions", "trials", "{}"),
            row("last change of V_th, at trial", "last_change_trial", "{}"),
            row("V_th at the end (mV)", "v_th_final", "{:.2f}", "v_th_final"),
            row("true reach (m)", "true_reach_m", "{:.3f}", "reach_m"),
            row("learned reach (m)", "learned_reach_m", "{:.3f}"),
            row("learned boundary k = D/E", "learned_reach_k", "{:.2f}"),
            row("test accuracy", "test_accuracy", "{:.2f}"),
            "",
            f"V_th ends {order} without the tool ({n['v_th_final']:.2f} mV) than with it "
            f"({t['v_th_final']:.2f} mV), {agrees} ({PAPER['no_tool']['v_th_final']} against "
            f"{PAPER['tool']['v_th_final']}). Its absolute value depends on the decision neuron's drive "
            "scale and on the robot's camera geometry (k at the reach boundary), which differ from the "
            "paper's Webots model; see docs/model.md.",
            "",
            "![V_th with and without the tool](threshold_tool_vs_no_tool.png)",
            "",
            "| | with the tool | no tool |",
            "| --- | --- | --- |",
            "| threshold (Fig. 5b / 8b) | ![](catch_tool/threshold.png) | ![](catch_no_tool/threshold.png) |",
            "| events along the line (Fig. 5a / 8a) | ![](catch_tool/events.png) | ![](catch_no_tool/events.png) |",
            "| frozen model on the test grid | ![](catch_tool/test.png) | ![](catch_no_tool/test.png) |",
            "| one decision, all layers | ![](catch_tool/decision_raster.png) | ![](catch_no_tool/decision_raster.png) |",
            "",
            *self._adoption_report(results.get("catch_adoption")),
            *self._bodies_report(results),
        ]

    @staticmethod
    def _bodies_report(results: dict[str, Result]) -> list[str]:
        """The same brain on every shipped body, with and without the tool: one table."""
        from robot_bridge.bodies import DEFAULT_BODY

        runs = []
        for key, result in results.items():
            s = result.summary
            if key in ("catch_tool", "catch_no_tool") or (
                key.startswith("catch_") and s["config"].get("body", DEFAULT_BODY) != DEFAULT_BODY
            ):
                runs.append(s)
        if len({s["config"]["body"] for s in runs}) < 2:
            return []
        runs.sort(key=lambda s: s["true_reach_m"])
        lines = [
            "## The same brain on every body (docs/bodies.md)",
            "",
            "One seed each, the same Eq. 3 settings; `sweeps/bodies.toml` (the humanoids) and "
            "`sweeps/bodies_stretch.toml` run 20 seeds (docs/bodies.md). Sorted by the true reach.",
            "",
            "| body | tool | true reach (m) | learned reach (m) | error | V_th (mV) | attempts |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for s in runs:
            lines.append(
                f"| {load_body(s['config']['body']).title} | {100 * s['tool_length_m']:.0f} cm | "
                f"{s['true_reach_m']:.3f} | {s['learned_reach_m']:.3f} | "
                f"{100 * s['learned_reach_error']:+.1f}% | {s['v_th_final']:.2f} | {s['attempts']} |"
            )
        v = [s["v_th_final"] for s in runs]
        ordered = all(a >= b for a, b in zip(v, v[1:], strict=False))
        lines += [
            "",
            "V_th "
            + (
                "falls as the true reach grows, across the bodies and tools."
                if ordered
                else "does not fall in the order of the true reach in this seed "
                f"({', '.join(f'{x:.2f}' for x in v)} mV)."
            ),
            "",
        ]
        return lines

    @staticmethod
    def _adoption_report(result: Result | None) -> list[str]:
        if result is None or not result.summary.get("switch"):
            return []
        sw = result.summary["switch"]
        adopted = sw["attempts_to_adopt"]
        when = (
            "never came within "
            if adopted is None
            else f"came within {100 * ADOPTION.adopt_tolerance:.0f}% of "
        )
        return [
            "## Tool adoption (the lowering branch of Eq. 3; Iriki, Tanaka and Iwamura 1996)",
            "",
            f"{sw['at_ball']} balls without the tool (V_th {sw['v_th_at_switch']:.2f} mV, true reach "
            f"{sw['true_reach_before_m']:.3f} m), then the {100 * sw['tool_after_m']:.0f} cm tool (true reach "
            f"{sw['true_reach_after_m']:.3f} m). The learned reach {when}the new true reach"
            + (
                ""
                if adopted is None
                else f" after {adopted} attempts ({sw['trials_to_adopt']} decisions)"
            )
            + f"; V_th ended at {result.summary['v_th_final']:.2f} mV, the learned reach "
            f"{result.summary['learned_reach_m']:.3f} m.",
            "",
            "![V_th with the tool given at the dashed line](catch_adoption/threshold.png)",
            "",
        ]


#: Tool adoption: ten balls without the tool, then the 12 cm tool for fifteen more.
ADOPTION = CatchConfig(
    tool_length_m=0.0, balls=25, switch_tool_at_ball=10, switch_tool_length_m=0.12, max_trials=400
)

#: The registered experiment (entry point ``catch`` of ``cx_bodysize.experiments``).
EXPERIMENT = register(CatchExperiment())


#: ``run_catch(config=None, seed=0, out_dir=None, ...)``: run the catch trials.
run_catch = run_alias(
    EXPERIMENT,
    "run_catch",
    "Run the catch-trial protocol of Fig. 5 (with the tool) or Fig. 8 (without).",
    seed="Seeds the balls (shared between tool and no tool), the scene noise and the exploration.",
    writes="``trials.csv``, ``model.json``, the figures",
    returns="""The summary (:class:`CatchSummary`: ``result["v_th_final"]``, ...; also
    ``summary.json``); in memory, ``result.trial_rows`` (as in trials.csv),
    ``result.test`` (the test grid) and ``result.model`` (the trained BodySizeModel).""",
    inputs={
        "model": (
            None,
            "BodySizeModel, optional",
            """A model to continue training (e.g. trained with the tool, now without it);
            a fresh one with V_th = 0 if None.""",
        ),
        "loop_params": (None, "LoopParams, optional", "Replaces ``config.loop``."),
        "animate": (False, "bool", "Also write ``trial.gif``, one trial in side view."),
    },
)


def _figures(summary: dict, rows: list[dict], test: dict, model, last) -> dict:
    from cx_bodysize.plotting import (
        new_figure,
        plot_catch_events,
        plot_catch_test,
        plot_decision_raster,
        plot_threshold,
    )

    def threshold():
        fig, ax = new_figure(figsize=(5, 3.2))
        plot_threshold(
            summary["v_th_trace"],
            ax=ax,
            v_th_start=summary["v_th_start"],
            paper_v_th=summary["paper"]["v_th_final"],
        )
        sw = summary.get("switch")
        if sw:
            ax.axvline(
                sw["at_trial"] + 0.5,
                color="k",
                ls="--",
                lw=0.8,
                label=f"tool {100 * sw['tool_before_m']:.0f} -> {100 * sw['tool_after_m']:.0f} cm",
            )
            ax.legend(fontsize=8)
        ax.set_title(
            f"V_th, {summary['tool_length_m'] * 100:.0f} cm tool (cf. paper Fig. {summary['paper']['figure']})"
        )
        return fig

    def events():
        fig, ax = new_figure(figsize=(6, 4))
        plot_catch_events(rows, ax=ax)
        return fig

    def decision_raster():
        # The loop's decisions stop at the decision neuron's first spike; the raster shows
        # the last one again over its whole window, with the V_th it was made with.
        replay = model.copy()
        replay.v_th = last.v_th
        full = replay.decide(last.alpha, last.beta, explore=False, stop_early=False)
        fig, ax = new_figure(figsize=(6, 4))
        plot_decision_raster(full, ax=ax)
        return fig

    def test_figure():
        fig, ax = new_figure(figsize=(5, 3))
        plot_catch_test(
            test["grid_m"],
            test["fired"],
            summary["true_reach_m"],
            summary["learned_reach_m"],
            test_accuracy=summary["test_accuracy"],
            ax=ax,
        )
        return fig

    figures = {"threshold": threshold, "events": events, "test": test_figure}
    if last is not None:
        figures["decision_raster"] = decision_raster
    return figures


def _animate(config: CatchConfig, seed: int, path: Path, frame_s: float = 0.05) -> None:
    """A GIF of one catch attempt in side view (a fresh scene, a ball inside the reach),
    drawn by ``robot_bridge.viz.animate`` every ``frame_s`` of simulated time."""
    from robot_bridge import viz

    scene = CatchScene(
        config.tool_length_m,
        0.6 * (0.22 + config.tool_length_m),
        seed=seed,
        step_noise=0.0,
        body=config.body,
    )

    def attempt(s: CatchScene) -> None:
        s.acquire_parallax()
        s.attempt_catch()
        s.stand()

    viz.animate(scene, attempt, path, frame_s=frame_s)
