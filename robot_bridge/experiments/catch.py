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

An experiment is a function of (config, seed): :func:`run_catch` returns the summary and,
given ``out_dir``, writes ``trials.csv`` (appended and flushed trial by trial),
figures, and last, atomically, ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cx_bodysize.geometry import parallax_ratio
from cx_bodysize.io import RowLog, atomic_write_bytes, ensure_out_dir, write_json
from cx_bodysize.model import BodySizeModel
from cx_bodysize.plasticity import PlasticityParams
from robot_bridge.loop import TRIAL_COLUMNS, CatchLoop, LoopParams, network_angles
from robot_bridge.scene import CatchScene

__all__ = ["CatchConfig", "PAPER", "ball_sequence", "evaluate_model", "run_catch"]

#: The paper's figures for each configuration (Fig. 5b with the tool, Fig. 8b without).
PAPER = {
    "tool": {"v_th_final": 1.5, "trials": 40, "balls": 10, "reach_m": 0.34, "figure": "5b"},
    "no_tool": {"v_th_final": 1.9, "trials": 50, "balls": 10, "reach_m": 0.22, "figure": "8b"},
}


@dataclass(frozen=True)
class CatchConfig:
    """A catch experiment.

    Attributes
    ----------
    tool_length_m : float, m, in [0, 0.2]
        0.12 with the paper's tool, 0 without.
    balls : int
        Balls to present (paper: 10).
    max_trials : int
        Trials allowed in all; the run stops there even if balls remain.
    d_min_m, d_max_m : float, m
        Range of ball distances from the toes when a ball appears.
    centroid_noise_px : float, px
        Camera noise on the ball's image centre.
    step_noise : float
        Relative step-length noise of the approach.
    delta_v_th, explore_prob : float
        Eq. 3's dV_th (mV) and the exploration probability (see ``PlasticityParams``).
    test_lo_m, test_hi_m, test_step_m, test_exclusion_m : float, m
        The test grid of the frozen model, and the band around the true reach left out.
    """

    tool_length_m: float = 0.12
    balls: int = 10
    max_trials: int = 150
    d_min_m: float = 0.4
    d_max_m: float = 1.5
    centroid_noise_px: float = 0.0
    step_noise: float = 0.10
    delta_v_th: float = 0.1
    explore_prob: float = 0.1
    test_lo_m: float = 0.1
    test_hi_m: float = 0.8
    test_step_m: float = 0.01
    test_exclusion_m: float = 0.02

    def __post_init__(self) -> None:
        t = self.tool_length_m
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or not 0 <= t <= 0.2:
            raise ValueError(f"CatchConfig.tool_length_m must be in [0, 0.2] m, got {t!r}")
        for name in ("balls", "max_trials"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"CatchConfig.{name} must be a positive integer, got {v!r}")
        if not 0.05 < self.d_min_m <= self.d_max_m:
            raise ValueError(
                f"CatchConfig needs 0.05 < d_min_m <= d_max_m, got {self.d_min_m!r}, {self.d_max_m!r}"
            )
        if not math.isfinite(self.centroid_noise_px) or self.centroid_noise_px < 0:
            raise ValueError(f"CatchConfig.centroid_noise_px must be >= 0 px, got {self.centroid_noise_px!r}")
        if not 0 < self.test_lo_m < self.test_hi_m or self.test_step_m <= 0:
            raise ValueError("CatchConfig's test grid needs 0 < test_lo_m < test_hi_m and test_step_m > 0")

    @property
    def label(self) -> str:
        """``"tool"`` or ``"no_tool"``."""
        return "tool" if self.tool_length_m > 0 else "no_tool"


def ball_sequence(seed: int, n: int, d_min_m: float, d_max_m: float) -> np.ndarray:
    """Distances (m) of the balls in order of appearance; independent of the tool."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xBA11]))
    return rng.uniform(d_min_m, d_max_m, n)


def _streams(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    scene_ss, model_ss = np.random.SeedSequence([int(seed), 0xC47C]).spawn(2)
    return scene_ss, model_ss


def evaluate_model(model: BodySizeModel, config: CatchConfig, true_reach_m: float) -> dict:
    """Test a frozen model on the distance grid; find its learned reach in metres.

    Each grid distance is measured through the camera (a noise-free scene); all the
    decisions are made in one batched network run with the model's V_th.
    """
    grid = np.arange(config.test_lo_m, config.test_hi_m + 1e-9, config.test_step_m)
    scene = CatchScene(config.tool_length_m, float(grid[0]), seed=0, step_noise=0.0)
    angles, k_measured = [], np.full(grid.size, np.nan)
    for i, d in enumerate(grid):
        scene.place_ball(float(d))
        angles.append(network_angles(*scene.acquire_parallax()[:2]))
        if angles[-1] is not None:
            k_measured[i] = parallax_ratio(*angles[-1])
    usable = np.array([a is not None for a in angles])
    fired = np.zeros(grid.size, dtype=bool)  # no parallax: no decision to reach
    if usable.any():
        ab = np.array([a for a in angles if a is not None])
        fired[usable] = model.fires_batch(ab[:, 0], ab[:, 1])
    reachable = grid <= true_reach_m
    keep = np.abs(grid - true_reach_m) > config.test_exclusion_m
    accuracy = float(np.mean(fired[keep] == reachable[keep]))
    # The learned reach: the model's decision boundary k converted to metres on the ground
    # through the camera's own k(d) on this grid. k(d) wobbles by a few hundredths (the
    # head tracks the ball), so it is made non-decreasing before it is inverted.
    boundary_k = model.boundary_k()
    ok = np.isfinite(k_measured)
    kd, dd = np.maximum.accumulate(k_measured[ok]), grid[ok]
    if not math.isfinite(boundary_k) or boundary_k < kd[0]:
        learned = 0.0
    elif boundary_k >= kd[-1]:
        learned = math.inf
    else:
        learned = float(np.interp(boundary_k, kd, dd))
    return {
        "grid_m": grid, "fired": fired, "reachable": reachable, "usable": usable,
        "test_accuracy": accuracy, "learned_reach_m": learned, "learned_reach_k": boundary_k,
        "k_measured": k_measured,
    }


def run_catch(
    config: CatchConfig = CatchConfig(),
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    model: BodySizeModel | None = None,
    engine: str | None = None,
    loop_params: LoopParams | None = None,
    progress: bool = False,
    figures: bool = True,
    animate: bool = False,
) -> dict:
    """Run the catch-trial protocol of Fig. 5 (with the tool) or Fig. 8 (without).

    Parameters
    ----------
    config : CatchConfig
    seed : int
        Seeds the balls (shared between tool and no tool), the scene noise and the
        exploration.
    out_dir : path-like, optional
        Where to write ``trials.csv``, the figures and ``summary.json``.
    model : BodySizeModel, optional
        A model to continue training (e.g. trained with the tool, now without it); a fresh
        one with V_th = 0 if None.
    progress : bool
        Show a progress bar on the terminal.
    animate : bool
        Also write ``trial.gif``, one trial in side view.

    Returns
    -------
    dict
        The summary (also written as ``summary.json``), with ``v_th_trace``; in memory
        only, also ``trial_rows`` (as in trials.csv), ``test`` (the test grid) and
        ``model`` (the trained BodySizeModel).
    """
    out = None if out_dir is None else ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    scene_ss, model_ss = _streams(seed)
    if model is None:
        model = BodySizeModel(
            plasticity=PlasticityParams(delta_v_th=config.delta_v_th, explore_prob=config.explore_prob),
            seed=np.random.default_rng(model_ss), engine=engine,
        )
    v_th_start = model.v_th
    distances = ball_sequence(seed, config.balls, config.d_min_m, config.d_max_m)
    scene = CatchScene(
        config.tool_length_m, float(distances[0]), seed=scene_ss,
        centroid_noise_px=config.centroid_noise_px, step_noise=config.step_noise,
    )
    loop = CatchLoop(scene, model, loop_params)
    log = RowLog(None if out is None else out / "trials.csv", TRIAL_COLUMNS)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.balls, desc=f"catch ({config.label})", unit="ball", leave=False)
    try:
        while loop.ball < config.balls and loop.trial < config.max_trials:
            ball_before = loop.ball
            row = loop.step()
            log.append(row)
            if loop.ball > ball_before:
                if bar is not None:
                    bar.update(1)
                if loop.ball < config.balls:
                    scene.stand()
                    scene.place_ball(float(distances[loop.ball]))
    finally:
        log.close()
        if bar is not None:
            bar.close()
    learn_wall = time.perf_counter() - t0
    rows = log.rows
    true_reach = scene.true_reach_m()
    test = evaluate_model(model, config, true_reach)
    paper = PAPER[config.label]
    summary = {
        "experiment": "catch",
        "seed": seed,
        "config": dataclasses.asdict(config),
        "tool_length_m": config.tool_length_m,
        "balls": config.balls,
        "balls_caught": loop.ball,
        "trials": loop.trial,
        "v_th_start": v_th_start,
        "v_th_trace": [r["v_th"] for r in rows],
        "v_th_final": model.v_th,
        "learned_reach_k": test["learned_reach_k"],
        "learned_reach_m": test["learned_reach_m"],
        "true_reach_m": true_reach,
        "test_accuracy": test["test_accuracy"],
        "ball_distances_m": distances,
        "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in sorted({str(r["outcome"]) for r in rows})},
        "paper": paper,
        "engine": model.network.engine,
        "wall_s": time.perf_counter() - t0,
        "learn_wall_s": learn_wall,
    }
    if out is not None:
        if figures:
            _figures(summary, rows, test, loop, out)
        if animate:
            _animate(config, seed, out / "trial.gif")
        write_json(out / "summary.json", summary, kind="catch")
    summary["trial_rows"] = rows
    summary["test"] = test
    summary["model"] = model
    return summary


def _figures(summary: dict, rows: list[dict], test: dict, loop: CatchLoop, out: Path) -> None:
    from cx_bodysize.plotting import (
        new_figure,
        plot_catch_events,
        plot_decision_raster,
        plot_threshold,
        save_figure,
    )

    fig, ax = new_figure(figsize=(5, 3.2))
    plot_threshold(summary["v_th_trace"], ax=ax, v_th_start=summary["v_th_start"],
                   paper_v_th=summary["paper"]["v_th_final"])
    ax.set_title(f"V_th, {summary['tool_length_m'] * 100:.0f} cm tool (cf. paper Fig. {summary['paper']['figure']})")
    save_figure(fig, out / "threshold.png")

    fig, ax = new_figure(figsize=(6, 4))
    plot_catch_events(rows, ax=ax)
    save_figure(fig, out / "events.png")

    if loop.last_decision is not None:
        # The loop's decisions stop at the decision neuron's first spike; the raster shows
        # the last one again over its whole window, with the V_th it was made with.
        last = loop.last_decision
        replay = loop.model.copy()
        replay.v_th = last.v_th
        full = replay.decide(last.alpha, last.beta, explore=False, stop_early=False)
        fig, ax = new_figure(figsize=(6, 4))
        plot_decision_raster(full, ax=ax)
        save_figure(fig, out / "decision_raster.png")

    fig, ax = new_figure(figsize=(5, 3))
    grid = test["grid_m"]
    ax.step(grid, test["fired"].astype(int), where="mid", label="fires (reach)")
    ax.axvline(summary["true_reach_m"], color="k", ls="--", lw=0.8, label="true reach")
    if math.isfinite(summary["learned_reach_m"]):
        ax.axvline(summary["learned_reach_m"], color="tab:red", ls=":", label="learned reach")
    ax.set_xlabel("ball distance from the toes (m)")
    ax.set_yticks([0, 1], ["silent", "fires"])
    ax.set_title(f"frozen model, test accuracy {summary['test_accuracy']:.2f}")
    ax.legend(fontsize=8)
    save_figure(fig, out / "test.png")


def _animate(config: CatchConfig, seed: int, path: Path, frame_s: float = 0.05) -> None:
    """A GIF of one catch attempt in side view (a fresh scene, a ball inside the reach).

    Frames are drawn by ``robot_bridge.viz.draw`` every ``frame_s`` of simulated time.
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    from robot_bridge import behaviours, viz

    scene = CatchScene(config.tool_length_m, 0.6 * (0.22 + config.tool_length_m), seed=seed, step_noise=0.0)
    frames: list = []
    every = max(1, int(round(frame_s / scene.dt_s)))
    real_step = scene.step

    def capture() -> None:
        fig = Figure(figsize=(4.5, 2.8), dpi=72)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        viz.draw(scene, ax, rays=False)
        ax.set_title(f"t = {scene.time_s:.2f} s", fontsize=8)
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("P"))

    def step(n: int = 1) -> None:
        for _ in range(int(n)):
            real_step(1)
            if int(round(scene.time_s / scene.dt_s)) % every == 0:
                capture()

    scene.step = step  # record while the motor programs run
    try:
        scene.acquire_parallax()
        scene.attempt_catch()
        behaviours.stand(scene)
    finally:
        scene.step = real_step
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=int(frame_s * 1000), loop=0)
    atomic_write_bytes(path, buf.getvalue())
