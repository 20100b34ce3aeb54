"""Arena runs: find, turn to, approach and catch balls in a top-view arena (paper Fig. 5a, 7, 8a).

The whole central complex drives the robot (``cx_bodysize.cx.CentralComplex``)::

    look          the camera's 58-degree field gives each visible ball's azimuth
    search        nothing seen and nothing remembered: turn one step (10 deg) and look again
    choose        several balls seen: the FB's visual choice picks the target (and keeps it)
    remember      the EB is cued at the target's azimuth; turns shift its bump (P-EN)
    steer         the FB compares the remembered bearing with the heading: turn steps
    approach      target ahead but small in the image (< min_ball_px): walk five steps
    decide        target ahead and near: a CatchLoop step on the sagittal CatchScene, with the
                  ball placed at the robot's distance; the PB + decision neuron decide and
                  Eq. 3 learns; whatever the sagittal robot walks, the arena robot walks too
    caught        the ball is replaced by the next one at a random position

With ``distractors > 0`` blue balls lie in the arena too; catching a red ball is rewarded,
a blue one is not, and the FB learns colour from that (three-factor rule). After the run,
Fig. 7: one target from three starting positions, with a fresh learning model and with a
frozen copy of the learned one; ``fired_not_taken`` events are counted for each.

The experiment ``arena`` (``cx-bodysize arena``) writes ``events.csv`` (appended as it
goes), ``model.json``, the figures ``trajectory.png``, ``fig7.png``, ``eb_raster.png`` and,
last, ``summary.json``. Every decision's row carries its :class:`~cx_bodysize.plasticity.Outcome`
(``outcome``), labelled the same way for a frozen model as for a learning one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cx_bodysize.cx import CentralComplex
from cx_bodysize.eb import EllipsoidBody
from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.fb import FEATURES, FanShapedBody
from cx_bodysize.io import RowLog
from cx_bodysize.model import BodySizeModel
from cx_bodysize.plasticity import Outcome
from cx_bodysize.validation import param, renamed
from robot_bridge.arena import ArenaParams, TopViewArena
from robot_bridge.experiments.common import (
    RecordsBody,
    RobotConfig,
    ToolFlags,
    new_model,
)
from robot_bridge.loop import CatchLoop
from robot_bridge.scene import CatchScene
from robot_bridge.tasks.catch import MAX_DECISIONS, MAX_STEPS

__all__ = [
    "ArenaConfig",
    "ArenaExperiment",
    "ArenaSummary",
    "EVENT_COLUMNS",
    "EXPERIMENT",
    "run_arena",
    "FIG7_TARGET",
    "FIG7_STARTS",
]

#: The moves of an arena run (balls x max_moves) at most: its work grows with them.
MAX_MOVES = 1_000_000

#: Columns of events.csv: the run ("learning", "fig7_learning", "fig7_after"), the event
#: ("search", "turn", "approach", "choice" or "decision"), the target ball, the robot's pose
#: (m, rad), the true distance and bearing of the target (m, rad), the EB's remembered
#: bearing (rad), the turn steps, the decision's Outcome value, V_th (mV) and the trial.
EVENT_COLUMNS = (
    "run",
    "event",
    "ball",
    "colour",
    "x_m",
    "y_m",
    "heading_rad",
    "distance_m",
    "bearing_rad",
    "eb_bearing_rad",
    "turn_steps",
    "outcome",
    "v_th",
    "trial",
)

#: Fig. 7: the target (x m, y m).
FIG7_TARGET = (1.0, 1.5)
#: Fig. 7: three starting poses (x m, y m, heading rad).
FIG7_STARTS = ((0.3, 0.3, 0.3), (1.0, 0.25, math.pi / 2), (1.75, 0.35, 2.6))


@renamed
@dataclass(frozen=True)
class ArenaConfig(RobotConfig):
    """An arena run.

    Attributes
    ----------
    tool_length_m : float, m, in [0, 0.2]
        0.12 with the paper's tool, 0 without.
    balls : int
        Red balls to catch (paper: 10).
    plasticity : PlasticityParams
        Eq. 3 (``[config.plasticity]``), as in :class:`~robot_bridge.tasks.catch.RobotConfig`.
    loop : LoopParams
        The closed loop's action sizes (its ``min_ball_px`` is the arena's approach test).
    distractors : int, in [0, 100]
        Blue balls in the arena at any time (0: none; > 0: the visual-learning run).
    max_moves : int, in [1, 100000]
        Moves (turn commands, search steps, approaches, decisions) allowed per ball; the
        moves of a run (balls x max_moves) are at most ``MAX_MOVES`` (1,000,000).
    min_ball_distance_m : float, m
        A new ball appears at least this far from the robot.
    cue_ms : float, ms, in (0, 10000]
        EB cue per look.
    approach_steps : int, in [1, 1000]
        Steps of one approach.
    fig7 : bool
        Also run Fig. 7 (three starts, during and after learning).
    body : str
        ``darwin_op2`` only: the top view is that robot's.
    """

    distractors: int = param(0, ge=0, le=100)
    max_moves: int = param(300, ge=1, le=MAX_DECISIONS)
    min_ball_distance_m: float = param(0.5, gt=0)  # m
    cue_ms: float = param(300.0, gt=0, le=10_000)  # ms
    approach_steps: int = param(5, ge=1, le=MAX_STEPS)
    fig7: bool = True

    task = "the arena"

    def _check(self) -> None:
        if self.body != "darwin_op2":
            raise self.fail(
                f"body must be 'darwin_op2': the arena's top view (ArenaParams: its camera's "
                f"320 px and 58 deg) is Darwin-OP2's alone, got body={self.body!r}"
            )
        moves = self.balls * self.max_moves
        if moves > MAX_MOVES:
            raise self.fail(
                f"allows {moves:,} moves (balls={self.balls!r} x max_moves={self.max_moves!r}); "
                f"at most {MAX_MOVES:,}"
            )


class _Runner:
    """One arena, one sagittal scene, one central complex; episodes towards one ball each."""

    def __init__(
        self,
        config: ArenaConfig,
        arena: TopViewArena,
        scene: CatchScene,
        cx: CentralComplex,
        log: RowLog,
    ) -> None:
        self.config, self.arena, self.scene, self.cx, self.log = config, arena, scene, cx, log
        self.path: dict[str, list] = {}

    def _event(self, run: str, event: str, target, loop: CatchLoop, **extra) -> None:
        a = self.arena
        row = {
            "run": run,
            "event": event,
            "ball": None if target is None else target.number,
            "colour": None if target is None else target.colour,
            "x_m": a.x,
            "y_m": a.y,
            "heading_rad": a.heading,
            "distance_m": None if target is None else a.distance_m(target),
            "bearing_rad": None if target is None else a.bearing(target),
            "eb_bearing_rad": self.cx.remembered_bearing,
            "v_th": loop.model.v_th,
            "trial": loop.trial,
        }
        row.update(extra)
        self.log.append(row)
        self.path.setdefault(run, []).append((a.x, a.y))

    def episode(self, run: str, loop: CatchLoop, target=None) -> tuple[object, bool, object]:
        """Go for a ball until one is caught or the move budget is spent.

        Returns (the ball caught or last targeted, caught?, the FB choice if one was made).
        """
        cfg, a, cx = self.config, self.arena, self.cx
        cx.eb.reset()
        choice = None
        search_dir = 1
        for _ in range(cfg.max_moves):
            sights = a.look()
            seen = None
            if target is None and sights:
                if len(sights) > 1:
                    features = np.array([[s.ball.colour == f for f in FEATURES] for s in sights])
                    choice = cx.choose(features)
                    idx = 0 if choice.index is None else choice.index
                    target = sights[idx].ball
                    self._event(run, "choice", target, loop)
                else:
                    target = sights[0].ball
            if target is not None:
                seen = next((s for s in sights if s.ball is target), None)
            if seen is None:
                cmd = cx.steer() if math.isfinite(cx.remembered_bearing) else None
                if cmd is None or cmd.turn_steps == 0:
                    turned = a.turn(search_dir)
                    if math.isfinite(cx.remembered_bearing):
                        cx.turned(turned)
                    self._event(run, "search", target, loop, turn_steps=search_dir)
                else:
                    turned = a.turn(cmd.turn_steps)
                    cx.turned(turned)
                    self._event(run, "turn", target, loop, turn_steps=cmd.turn_steps)
                continue
            cx.see(seen.azimuth)
            cmd = cx.steer()
            if cmd is not None and cmd.turn_steps != 0:
                search_dir = cmd.direction
                turned = a.turn(cmd.turn_steps)
                cx.turned(turned)
                self._event(run, "turn", target, loop, turn_steps=cmd.turn_steps)
                continue
            if seen.width_px < cfg.loop.min_ball_px:
                a.walk(cfg.approach_steps)
                self._event(run, "approach", target, loop)
                continue
            # The reach decision, in the sagittal plane at the robot's distance to the ball.
            if self.scene.posture_name != "stand":
                self.scene.stand()
            self.scene.place_ball(max(a.distance_m(target), self.scene.ball_params.radius_m))
            toe0 = self.scene.robot.toe_x()
            row = loop.step()
            walked = self.scene.robot.toe_x() - toe0
            if walked > 0:
                a.advance(walked)
            # The loop labels every decision with its Outcome, learning or frozen.
            self._event(run, "decision", target, loop, outcome=row["outcome"])
            if row["success"]:
                return target, True, choice
        return target, False, choice


@dataclass(frozen=True, kw_only=True)
class ArenaSummary(Summary):
    """The summary of an ``arena`` run (``summary.json``), besides the run's fields.

    Attributes
    ----------
    tool_length_m : float, m
        The robot's tool.
    balls : int
        Red balls to catch.
    balls_caught, distractors_caught : int
        Red balls and blue distractors taken.
    trials : int
        Reach decisions made while learning.
    v_th_final : float, mV
        V_th after learning.
    outcomes : dict of str -> int
        Learning decisions by Eq. 3 outcome.
    ball_positions : list of dict
        Every ball shown: its number, position (``x_m``, ``y_m``, m) and colour.
    fig7 : dict or None
        The Fig. 7 runs (``fig7_learning`` with a fresh model, ``fig7_after`` with the
        learned one), each with its starts, balls caught, attempts that fired and missed
        (``fired_not_taken``), and V_th at the end (``v_th_end``, mV); None without them.
    choices_red_fraction : float or None
        Fraction of the balls taken after a colour choice that were red (None: no choice).
    fb_weights : dict of str -> float
        The FB's learned weight of each visual feature.
    engine : str
        The engine that ran the brain.
    learn_wall_s : float, s
        Wall time of the learning phase.
    """

    tool_length_m: float
    balls: int
    balls_caught: int
    distractors_caught: int
    trials: int
    v_th_final: float
    outcomes: dict
    ball_positions: list
    fig7: dict | None
    choices_red_fraction: float | None
    fb_weights: dict
    engine: str
    learn_wall_s: float


class ArenaExperiment(ToolFlags, RecordsBody, Experiment):
    """The top-view arena with the whole central complex (``cx-bodysize arena``)."""

    name = "arena"
    config_type = ArenaConfig
    title = "the top-view arena with EB memory and FB steering (Fig. 5a, 7, 8a)"
    order = 50
    docs_report = "robot_bridge.experiments.arena_report"

    def warm_up_config(self, config: ArenaConfig) -> ArenaConfig:
        """One ball, no Fig. 7: the same EB, FB and PB code (the arena's first run on a new
        machine is mostly compiling them)."""
        return dataclasses.replace(config, balls=1, fig7=False)

    tables = {"events": EVENT_COLUMNS}
    summary_type = ArenaSummary
    #: The figures a sweep sums up.
    key_figures = ("balls_caught", "trials", "v_th_final")

    def run(self, config: ArenaConfig, seed: int, ctx: RunContext) -> Result:
        """Catch ``config.balls`` red balls, then (optionally) Fig. 7; see :func:`run_arena`."""
        t0 = time.perf_counter()
        ss = np.random.SeedSequence([int(seed), 0xA7E4A])
        ball_ss, arena_ss, scene_ss, model_ss, eb_ss, fb_ss, fig7_ss = ss.spawn(7)
        ball_rng = np.random.default_rng(ball_ss)
        arena = TopViewArena(
            ArenaParams(), pose=(1.0, 1.0, 0.0), seed=np.random.default_rng(arena_ss)
        )
        scene = CatchScene(config.tool_length_m, 0.5, seed=scene_ss)
        model = new_model(config, model_ss, ctx.engine)
        eb = EllipsoidBody(seed=np.random.default_rng(eb_ss), engine=ctx.engine)
        fb = FanShapedBody(seed=np.random.default_rng(fb_ss), engine=ctx.engine)
        cx = CentralComplex(model, fb, eb, cue_ms=config.cue_ms)
        log = ctx.table("events", EVENT_COLUMNS)
        runner = _Runner(config, arena, scene, cx, log)
        loop = CatchLoop(scene, model, config.loop)
        bar = ctx.bar(config.balls, f"arena ({config.label})", "ball")
        balls_shown = []

        def new_ball(colour: str):
            x, y = arena.random_position(ball_rng, config.min_ball_distance_m)
            b = arena.add_ball(x, y, colour, number=len(balls_shown))
            balls_shown.append({"number": b.number, "x_m": x, "y_m": y, "colour": colour})
            return b

        caught = 0
        distractors_caught = 0
        choices: list[dict] = []
        eb_record = None
        try:
            new_ball("red")
            for _ in range(config.distractors):
                new_ball("blue")
            attempts = 0
            while caught < config.balls and attempts < 3 * config.balls:
                attempts += 1
                target, ok, choice = runner.episode("learning", loop)
                i, t = eb.spikes()
                if eb_record is None or t.size > eb_record[0].size:
                    eb_record = (i, t, *eb.decode_trace())
                if not ok:
                    continue
                arena.remove_ball(target)
                if choice is not None:
                    reward = 1.0 if target.colour == "red" else 0.0
                    cx.reinforce(choice, reward)
                    choices.append({"colour": target.colour, "weights": fb.weights.copy()})
                if target.colour == "red":
                    caught += 1
                    bar.update(1)
                    if caught < config.balls:
                        new_ball("red")
                else:
                    distractors_caught += 1
                    new_ball("blue")
        finally:
            bar.close()
        trials = loop.trial
        learn_wall = time.perf_counter() - t0
        fig7 = _fig7(config, runner, model, fig7_ss, ctx.engine) if config.fig7 else None
        outcomes: dict[str, int] = {}
        for r in log.rows:
            if r["run"] == "learning" and r.get("outcome"):
                outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        summary = ArenaSummary(
            tool_length_m=config.tool_length_m,
            balls=config.balls,
            balls_caught=caught,
            distractors_caught=distractors_caught,
            trials=trials,
            v_th_final=model.v_th,
            outcomes=outcomes,
            ball_positions=balls_shown,
            fig7=fig7,
            choices_red_fraction=None
            if not choices
            else float(np.mean([c["colour"] == "red" for c in choices])),
            fb_weights=dict(zip(FEATURES, map(float, fb.weights), strict=True)),
            engine=model.network.engine,
            learn_wall_s=learn_wall,
        )
        figures = _figures(summary, log.rows, balls_shown, eb_record)
        return Result(
            summary,
            figures,
            {"events": log.rows, "paths": runner.path, "model": model},
            {"model.json": model.save},
        )

    def headline(self, result: Result) -> str:
        """Balls, trials and V_th."""
        s = result.summary
        return (
            f"arena ({s['tool_length_m'] * 100:.0f} cm tool): {s['balls_caught']}/{s['balls']} balls in "
            f"{s['trials']} trials, V_th {s['v_th_final']:.2f} mV"
        )

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """The arena section of ``reproduce``'s report, its sentences derived from the numbers."""
        s = results[self.name].summary
        lines = [
            "## The arena: EB spatial memory and FB steering (Fig. 1, 5a, 7)",
            "",
            f"With a {s['tool_length_m'] * 100:.0f} cm tool: {s['balls_caught']}/{s['balls']} balls caught in "
            f"{s['trials']} trials, V_th {s['v_th_final']:.2f} mV at the end.",
            "",
        ]
        if s.get("fig7"):
            a, b = s["fig7"]["fig7_learning"], s["fig7"]["fig7_after"]
            lines += [
                f'Fig. 7, one target from {a["starts"]} starts: {a["fired_not_taken"]} "fired and not taken" '
                f"events with a fresh model (during learning), {b['fired_not_taken']} with the frozen learned "
                f"model (after it); caught {a['caught']} and {b['caught']} of {a['starts']}.",
                "",
            ]
        lines += [
            "![trajectory (Fig. 5a)](arena/trajectory.png)",
            "",
            "![one target from three starts (Fig. 7)](arena/fig7.png)",
            "",
            "![EB raster and decoded bearing](arena/eb_raster.png)",
            "",
        ]
        return lines


#: The registered experiment (entry point ``arena`` of ``cx_bodysize.experiments``).
EXPERIMENT = register(ArenaExperiment())


#: ``run_arena(config=None, seed=0, out_dir=None, ...)``: run the arena.
run_arena = run_alias(
    EXPERIMENT,
    "run_arena",
    "Run the arena: catch ``config.balls`` red balls, then (optionally) Fig. 7.",
    seed="Seeds the ball positions, the robot's noise, the EB, FB and the exploration.",
    writes="``events.csv``, ``model.json``, the figures",
    returns="""The summary (:class:`ArenaSummary`): ``balls``, ``balls_caught``, ``trials``,
    ``v_th_final``, ``fig7`` counts, ``choices_red_fraction`` (visual-learning run); in
    memory also ``result.events`` (rows of events.csv), ``result.paths`` and
    ``result.model``.""",
)


def _fig7(config: ArenaConfig, runner: _Runner, learned: BodySizeModel, ss, engine) -> dict:
    """One target from three starts: with a fresh, learning model, then the frozen learned one."""
    fresh = new_model(config, ss, engine, network=learned.network)  # its own V_th, no second build
    result = {}
    for run, model, learn in (
        ("fig7_learning", fresh, True),
        ("fig7_after", learned.copy(), False),
    ):
        loop = CatchLoop(runner.scene, model, learn=learn)
        counts = {"fired_not_taken": 0, "caught": 0, "starts": len(FIG7_STARTS)}
        for start in FIG7_STARTS:
            a = runner.arena
            a.balls = []
            a.set_pose(*start)
            target = a.add_ball(*FIG7_TARGET, "red", number=0)
            n0 = len(runner.log.rows)
            _, ok, _ = runner.episode(run, loop, target)
            counts["caught"] += int(ok)
            counts["fired_not_taken"] += sum(
                r.get("outcome") == Outcome.INCORRECT_ATTEMPT.value for r in runner.log.rows[n0:]
            )
            runner.path.setdefault(run, []).append((math.nan, math.nan))  # break between starts
        counts["v_th_end"] = model.v_th
        result[run] = counts
    return result


def _figures(summary: dict, rows: list[dict], balls: list[dict], eb_record) -> dict:
    from matplotlib.figure import Figure

    from cx_bodysize.plotting import new_figure, plot_eb_record, plot_trajectory

    def trajectory():
        fig, ax = new_figure(figsize=(5.5, 5.5))
        fig_no = "5a" if summary["tool_length_m"] > 0 else "8a"
        plot_trajectory(
            rows,
            run="learning",
            balls=balls,
            ax=ax,
            title=f"arena, {summary['tool_length_m'] * 100:.0f} cm tool: {summary['balls_caught']} of "
            f"{summary['balls']} balls, {summary['trials']} trials (cf. paper Fig. {fig_no})",
        )
        return fig

    def fig7():
        fig = Figure(figsize=(10, 5))
        target = [{"number": 0, "x_m": FIG7_TARGET[0], "y_m": FIG7_TARGET[1], "colour": "red"}]
        for k, run in enumerate(("fig7_learning", "fig7_after")):
            c = summary["fig7"][run]
            plot_trajectory(
                rows,
                run=run,
                balls=target,
                ax=fig.add_subplot(1, 2, k + 1),
                title=f"{'(a) during learning' if k == 0 else '(b) after learning'}: "
                f"{c['fired_not_taken']} fired and not taken",
            )
        return fig

    def eb_raster():
        i, t, tt, bearings = eb_record
        fig, ax = new_figure(figsize=(7, 4))
        plot_eb_record(i, t, tt, bearings, ax=ax)
        ax.set_title("EB ring: spikes and the decoded target bearing (longest episode)")
        return fig

    figures = {"trajectory": trajectory}
    if summary["fig7"] is not None:
        figures["fig7"] = fig7
    if eb_record is not None:
        figures["eb_raster"] = eb_raster
    return figures
