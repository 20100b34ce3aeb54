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

:func:`run_arena` writes ``events.csv`` (appended as it goes), the figures, and last,
atomically, ``summary.json``.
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
from cx_bodysize.fb import FEATURES, FanShapedBody
from cx_bodysize.io import RowLog, ensure_out_dir, write_json
from cx_bodysize.model import BodySizeModel
from cx_bodysize.plasticity import PlasticityParams
from robot_bridge.arena import ArenaParams, TopViewArena
from robot_bridge.loop import CatchLoop, LoopParams
from robot_bridge.scene import CatchScene

__all__ = ["ArenaConfig", "EVENT_COLUMNS", "run_arena", "FIG7_TARGET", "FIG7_STARTS"]

#: Columns of events.csv.
EVENT_COLUMNS = ("run", "event", "ball", "colour", "x_m", "y_m", "heading_rad", "distance_m",
                 "bearing_rad", "eb_bearing_rad", "turn_steps", "outcome", "v_th", "trial")

#: Fig. 7: the target (x m, y m).
FIG7_TARGET = (1.0, 1.5)
#: Fig. 7: three starting poses (x m, y m, heading rad).
FIG7_STARTS = ((0.3, 0.3, 0.3), (1.0, 0.25, math.pi / 2), (1.75, 0.35, 2.6))



@dataclass(frozen=True)
class ArenaConfig:
    """An arena run.

    Attributes
    ----------
    tool_length_m : float, m, in [0, 0.2]
        0.12 with the paper's tool, 0 without.
    balls : int
        Red balls to catch (paper: 10).
    distractors : int
        Blue balls in the arena at any time (0: none; > 0: the visual-learning run).
    max_moves : int
        Moves (turn commands, search steps, approaches, decisions) allowed per ball.
    min_ball_distance_m : float, m
        A new ball appears at least this far from the robot.
    cue_ms : float, ms
        EB cue per look.
    approach_steps : int
        Steps of one approach.
    delta_v_th, explore_prob : float
        Eq. 3's dV_th (mV) and the exploration probability.
    fig7 : bool
        Also run Fig. 7 (three starts, during and after learning).
    """

    tool_length_m: float = 0.12
    balls: int = 10
    distractors: int = 0
    max_moves: int = 300
    min_ball_distance_m: float = 0.5
    cue_ms: float = 300.0
    approach_steps: int = 5
    delta_v_th: float = 0.1
    explore_prob: float = 0.1
    fig7: bool = True

    def __post_init__(self) -> None:
        t = self.tool_length_m
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or not 0 <= t <= 0.2:
            raise ValueError(f"ArenaConfig.tool_length_m must be in [0, 0.2] m, got {t!r}")
        for name, lo in (("balls", 1), ("distractors", 0), ("max_moves", 1), ("approach_steps", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"ArenaConfig.{name} must be an integer >= {lo}, got {v!r}")
        for name in ("min_ball_distance_m", "cue_ms", "delta_v_th"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"ArenaConfig.{name} must be a finite number > 0, got {v!r}")
        if not 0 <= self.explore_prob <= 1:
            raise ValueError(f"ArenaConfig.explore_prob must be in [0, 1], got {self.explore_prob!r}")

    @property
    def label(self) -> str:
        """``"tool"`` or ``"no_tool"``."""
        return "tool" if self.tool_length_m > 0 else "no_tool"


class _Runner:
    """One arena, one sagittal scene, one central complex; episodes towards one ball each."""

    def __init__(self, config: ArenaConfig, arena: TopViewArena, scene: CatchScene, cx: CentralComplex,
                 log: RowLog) -> None:
        self.config, self.arena, self.scene, self.cx, self.log = config, arena, scene, cx, log
        self.loop_params = LoopParams()
        self.path: dict[str, list] = {}

    def _event(self, run: str, event: str, target, loop: CatchLoop, **extra) -> None:
        a = self.arena
        row = {
            "run": run, "event": event, "ball": None if target is None else target.number,
            "colour": None if target is None else target.colour, "x_m": a.x, "y_m": a.y,
            "heading_rad": a.heading,
            "distance_m": None if target is None else a.distance_m(target),
            "bearing_rad": None if target is None else a.bearing(target),
            "eb_bearing_rad": self.cx.remembered_bearing, "v_th": loop.model.v_th, "trial": loop.trial,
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
            if seen.width_px < self.loop_params.min_ball_px:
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
            # Events from what the robot did and saw, so that a frozen model (no learning,
            # outcome None) is labelled the same way as a learning one.
            if row["success"]:
                event = "taken"
            elif row["attempted"]:
                event = "fired_not_taken" if row["fired"] else "explored_not_taken"
            else:
                event = "decision_approach"
            self._event(run, event, target, loop, outcome=row["outcome"])
            if row["success"]:
                return target, True, choice
        return target, False, choice


def _model(config: ArenaConfig, ss, engine, network=None) -> BodySizeModel:
    return BodySizeModel(
        plasticity=PlasticityParams(delta_v_th=config.delta_v_th, explore_prob=config.explore_prob),
        seed=np.random.default_rng(ss), engine=engine, network=network,
    )


def run_arena(
    config: ArenaConfig = ArenaConfig(),
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    engine: str | None = None,
    progress: bool = False,
    figures: bool = True,
) -> dict:
    """Run the arena: catch ``config.balls`` red balls, then (optionally) Fig. 7.

    Parameters
    ----------
    config : ArenaConfig
    seed : int
        Seeds the ball positions, the robot's noise, the EB, FB and the exploration.
    out_dir : path-like, optional
        Where to write ``events.csv``, the figures and ``summary.json`` (last).
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    progress : bool
        Show a progress bar.
    figures : bool
        Write the PNG figures (with ``out_dir``).

    Returns
    -------
    dict
        The summary: ``balls``, ``balls_caught``, ``trials``, ``v_th_final``,
        ``fig7`` counts, ``choices`` (visual-learning run), ``wall_s``; in memory only also
        ``events`` (rows of events.csv), ``paths`` and ``model``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got seed={seed!r}")
    out = None if out_dir is None else ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    ss = np.random.SeedSequence([int(seed), 0xA7E4A])
    ball_ss, arena_ss, scene_ss, model_ss, eb_ss, fb_ss, fig7_ss = ss.spawn(7)
    ball_rng = np.random.default_rng(ball_ss)
    arena = TopViewArena(ArenaParams(), pose=(1.0, 1.0, 0.0), seed=np.random.default_rng(arena_ss))
    scene = CatchScene(config.tool_length_m, 0.5, seed=scene_ss)
    model = _model(config, model_ss, engine)
    eb = EllipsoidBody(seed=np.random.default_rng(eb_ss), engine=engine)
    fb = FanShapedBody(seed=np.random.default_rng(fb_ss), engine=engine)
    cx = CentralComplex(model, fb, eb, cue_ms=config.cue_ms)
    log = RowLog(None if out is None else out / "events.csv", EVENT_COLUMNS)
    runner = _Runner(config, arena, scene, cx, log)
    loop = CatchLoop(scene, model)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.balls, desc=f"arena ({config.label})", unit="ball", leave=False)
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
                if bar is not None:
                    bar.update(1)
                if caught < config.balls:
                    new_ball("red")
            else:
                distractors_caught += 1
                new_ball("blue")
    finally:
        if bar is not None:
            bar.close()
    trials = loop.trial
    learn_wall = time.perf_counter() - t0
    fig7 = None
    if config.fig7:
        fig7 = _fig7(config, runner, model, fig7_ss, engine)
    log.close()
    outcomes: dict[str, int] = {}
    for r in log.rows:
        if r["run"] == "learning" and r.get("outcome"):
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    summary = {
        "experiment": "arena",
        "seed": int(seed),
        "config": dataclasses.asdict(config),
        "tool_length_m": config.tool_length_m,
        "balls": config.balls,
        "balls_caught": caught,
        "distractors_caught": distractors_caught,
        "trials": trials,
        "v_th_final": model.v_th,
        "outcomes": outcomes,
        "ball_positions": balls_shown,
        "fig7": fig7,
        "choices_red_fraction": None if not choices else float(np.mean([c["colour"] == "red" for c in choices])),
        "fb_weights": dict(zip(FEATURES, map(float, fb.weights), strict=True)),
        "engine": model.network.engine,
        "learn_wall_s": learn_wall,
        "wall_s": time.perf_counter() - t0,
    }
    if out is not None:
        if figures:
            _figures(summary, log.rows, balls_shown, eb_record, out)
        write_json(out / "summary.json", summary, kind="arena")
    summary["events"] = log.rows
    summary["model"] = model
    return summary


def _fig7(config: ArenaConfig, runner: _Runner, learned: BodySizeModel, ss, engine) -> dict:
    """One target from three starts: with a fresh, learning model, then the frozen learned one."""
    fresh = _model(config, ss, engine, network=learned.network)  # its own V_th, no second build
    result = {}
    for run, model, learn in (("fig7_learning", fresh, True), ("fig7_after", learned.copy(), False)):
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
            counts["fired_not_taken"] += sum(r["event"] == "fired_not_taken" for r in runner.log.rows[n0:])
            runner.path.setdefault(run, []).append((math.nan, math.nan))  # break between starts
        counts["v_th_end"] = model.v_th
        result[run] = counts
    return result


_STYLE = {
    "approach": ("^", "tab:green", "approach"),
    "decision_approach": ("^", "tab:green", "approach"),
    "fired_not_taken": ("x", "tab:orange", "fired and not taken"),
    "explored_not_taken": ("s", "tab:purple", "explored, not taken"),
    "taken": ("*", "tab:red", "taken"),
}


def _plot_run(ax, rows, run, balls, title):
    xs = [r["x_m"] for r in rows if r["run"] == run]
    ys = [r["y_m"] for r in rows if r["run"] == run]
    ax.plot(xs, ys, "-", color="0.6", lw=0.8)
    seen = set()
    for r in rows:
        if r["run"] != run or r["event"] not in _STYLE:
            continue
        m, c, label = _STYLE[r["event"]]
        ax.plot(r["x_m"], r["y_m"], m, color=c, ms=7, label=None if label in seen else label)
        seen.add(label)
    for b in balls:
        ax.plot(b["x_m"], b["y_m"], "o", mfc="none", mec=b["colour"], ms=11)
        ax.annotate(str(b["number"] + 1), (b["x_m"], b["y_m"]), xytext=(6, 4), textcoords="offset points",
                    color=b["colour"], fontsize=8)
    ax.set_xlim(0, 2)
    ax.set_ylim(0, 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")


def _figures(summary: dict, rows: list[dict], balls: list[dict], eb_record, out: Path) -> None:
    from matplotlib.figure import Figure

    from cx_bodysize.plotting import new_figure, plot_raster, save_figure

    fig, ax = new_figure(figsize=(5.5, 5.5))
    fig_no = "5a" if summary["tool_length_m"] > 0 else "8a"
    _plot_run(ax, rows, "learning", balls,
              f"arena, {summary['tool_length_m'] * 100:.0f} cm tool: {summary['balls_caught']} of "
              f"{summary['balls']} balls, {summary['trials']} trials (cf. paper Fig. {fig_no})")
    save_figure(fig, out / "trajectory.png")

    if summary["fig7"] is not None:
        fig = Figure(figsize=(10, 5))
        target = [{"number": 0, "x_m": FIG7_TARGET[0], "y_m": FIG7_TARGET[1], "colour": "red"}]
        for k, run in enumerate(("fig7_learning", "fig7_after")):
            ax = fig.add_subplot(1, 2, k + 1)
            c = summary["fig7"][run]
            _plot_run(ax, rows, run, target,
                      f"{'(a) during learning' if k == 0 else '(b) after learning'}: "
                      f"{c['fired_not_taken']} fired and not taken")
        save_figure(fig, out / "fig7.png")

    if eb_record is not None:
        i, t, tt, bearings = eb_record
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        n = 32
        plot_raster(i, t, ax=ax, c="k", s=2)
        ok = np.isfinite(bearings)
        col = np.mod(bearings, 2 * np.pi) / (2 * np.pi) * n
        ax.plot(tt[ok], col[ok], ".", color="tab:red", ms=2, label="decoded bearing")
        ax.set_ylabel("E-PG column")
        ax.set_title("EB ring: spikes and the decoded target bearing (longest episode)")
        ax.legend(fontsize=7)
        save_figure(fig, out / "eb_raster.png")
