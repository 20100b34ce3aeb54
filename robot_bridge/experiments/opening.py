"""Passing under a lintel: two output neurons for body occupancy, upright and crouched.

The paper's conclusion: "the possibility to pass through a door depending on its own body
occupancy". On one PB, ``passes_upright`` and ``passes_crouched`` (``prefers="far"``: they
fire for large k, high lintels) learn by their own Eq. 3 through :class:`~robot_bridge.
agent.BodySizeAgent` in :class:`~robot_bridge.tasks.opening.OpeningEnv`: ``lintels``
lintels, the helmet given (or taken) after ``switch_helmet_at``, then the frozen test grid.
A neuron's learned clearance is where it starts firing on a grid of lintels seen by a
noise-free camera (`OpeningConfig.grid_m`, around the body's lintels); the true one the
highest lintel that touches the body in that pass
(:func:`~robot_bridge.opening.true_clearance_m`). A body without a crouch (Hello Robot
Stretch) has ``passes_upright`` alone (`OpeningConfig.passes`). Writes ``passes.csv``, ``model.json``,
``threshold.png``, ``curves.png`` and ``summary.json`` (a plain dict).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from cx_bodysize.experiment import Experiment, Result, register
from cx_bodysize.output import DecisionParams
from robot_bridge.agent import BodySizeAgent
from robot_bridge.experiments.common import (
    Recorder,
    RecordsBody,
    first_within,
    output_model,
    robot_nwb,
)
from robot_bridge.tasks.base import network_angles, run_episode
from robot_bridge.tasks.opening import (
    OpeningConfig,
    OpeningEnv,
    opening_streams,
    physics,
    scene_class,
)

NAMES = ("passes_upright", "passes_crouched")
PASS = ("upright", "crouched")  # the options of NAMES, in order


def neurons(c: OpeningConfig) -> list[tuple[str, str]]:
    """The config's neurons and their passes, in order (`OpeningConfig.options`)."""
    return [(f"passes_{o}", o) for o in c.options]


COLUMNS = (
    *"phase trial lintel_m helmet_m E_m t_start_s alpha beta t_stop_s k neuron explore".split(),
    *"attempted success outcome v_th_upright v_th_crouched".split(),
)


@functools.lru_cache(maxsize=4)
def _grid_angles(elevation_deg: float, body, grid: tuple) -> np.ndarray:
    """The network's angles for each lintel of ``grid`` after a noise-free approach."""
    scene = scene_class(body)(float(grid[0]), 0, elevation_deg=elevation_deg, body=body)
    out = []
    for h in grid:
        scene.set_lintel(float(h), 0.9)
        scene.approach()
        out.append(network_angles(*scene.acquire_parallax()[:2]) or (np.nan, np.nan))
    return np.array(out)


def learned_clearances(model, config: OpeningConfig, v_th=None) -> dict:
    """Each neuron's learned clearance (m): halfway from the lowest lintel of the config's
    grid (`OpeningConfig.grid_m`) it fires for to the one below (the grid's foot if it
    fires there, inf if nowhere), seen from the config's body at its ``elevation_deg``."""
    grid = config.grid_m
    ab = _grid_angles(config.elevation_deg, config.robot_body, tuple(grid.tolist()))
    ok = np.isfinite(ab[:, 0])
    names = [n for n, _ in neurons(config)]
    fired = np.zeros((grid.size, len(names)), dtype=bool)
    fired[ok] = model.fires_batch(ab[ok, 0], ab[ok, 1], v_th)
    first = [np.flatnonzero(f) for f in fired.T]
    return {
        n: math.inf
        if not i.size
        else float(grid[0] if i[0] == 0 else grid[i[0] - 1 : i[0] + 1].mean())
        for n, i in zip(names, first, strict=True)
    }


def _row(before: dict, rec: dict, after: dict) -> dict:
    """A row of ``passes.csv`` from the lintel's info, the agent's record and the step's."""
    row = {k: before.get(k) for k in COLUMNS[:6]} | {k: rec.get(k) for k in COLUMNS[9:15]}
    row |= {"alpha": before["alpha_signed"], "beta": before["beta_signed"]}
    row |= {"t_stop_s": after["t_stop_s"]}
    row |= {f"v_th_{o}": rec["v_th"].get(n) for n, o in zip(NAMES, PASS, strict=True)}
    return {k: row[k] for k in COLUMNS}


def _errors(learned: dict, true: dict, tol: float) -> dict:
    err = {n: (learned[n] - true[n]) / true[n] for n in learned}
    return {"error": err, "within_tolerance": {n: bool(abs(err[n]) <= tol) for n in learned}}


class OpeningExperiment(RecordsBody, Experiment):
    """The robot under lintels (``cx-bodysize opening``): two neurons for body occupancy."""

    name, config_type, order, nwb = "opening", OpeningConfig, 28, True
    docs_report = "robot_bridge.experiments.opening_report"
    title = "beyond the paper: passing under a lintel upright or crouched (the paper's door)"
    tables = {"passes": COLUMNS}
    key_figures = tuple(f"{a}_{o}" for a in ("error", "approaches_to_adopt") for o in PASS)

    def run(self, config: OpeningConfig, seed: int, ctx) -> Result:
        """Learn both neurons, switch the helmet, test them frozen on a grid."""
        c, names = config, tuple(n for n, _ in neurons(config))
        far = DecisionParams(prefers="far")
        model = output_model(c, names, opening_streams(seed)[2], ctx.engine, decision_params=far)
        env, agent, at_switch = OpeningEnv(c, phases=("learn", "test")), BodySizeAgent(model), []

        def switched(before: dict, after: dict) -> None:
            if after.get("switch"):
                at_switch.append(learned_clearances(model, c))

        log = ctx.table("passes", COLUMNS)
        record = Recorder(agent, log, _row, then=switched, freeze_at_test=True)
        run_episode(env, agent, seed=seed, on_trial=record)
        rows, decisions = log.rows, record.decisions
        summary = _summary(c, env.scene, model, rows, at_switch)
        data = {
            "trial_rows": rows,
            "model": model,
            "nwb": lambda: nwb_content(rows, decisions, model.pb_params, c.robot_body, c.options),
        }
        return Result(summary, _figures(summary, rows, c), data, {"model.json": model.save})

    def headline(self, result: Result) -> str:
        """Both learned clearances against the true ones."""
        s = result.summary
        return "opening: " + ", ".join(
            f"{o} {100 * s['learned_clearance_m'][n]:.1f} cm (true {100 * s['true_clearance_m'][n]:.1f})"
            for n, o in ((n, n.split("_")[1]) for n in s["learned_clearance_m"])
        )

    def reproduce_runs(self) -> list:
        """The helmet given after 100 lintels."""
        return [("opening", OpeningConfig())]

    def report(self, results: dict, out) -> list[str]:
        """The opening section of ``reproduce``'s report, derived from the numbers."""
        s = results["opening"].summary
        line = "; ".join(
            f"{o}: learned {100 * s['learned_clearance_m'][n]:.1f} cm, true "
            f"{100 * s['true_clearance_m'][n]:.1f} cm ({100 * s['error'][n]:+.1f}%), the helmet "
            f"adopted after {s.get('approaches_to_adopt_' + o)} approaches"
            for n, o in ((n, n.split("_")[1]) for n in s["learned_clearance_m"])
        )
        return [
            "## Beyond the paper: passing under a lintel",
            "",
            f"With the helmet on at the end, {line}.",
            "",
            "![attempts and contacts against lintel height](opening/curves.png)",
            "",
        ]


def _summary(c: OpeningConfig, scene, model, rows: list, at_switch: list) -> dict:
    truth = physics(c.robot_body).true_clearance_m
    true = {n: truth(scene, o) for n, o in neurons(c)}
    learned = learned_clearances(model, c)
    s = {
        "true_clearance_m": true,
        "learned_clearance_m": learned,
        **_errors(learned, true, c.adopt_tolerance),
    }
    s |= {f"error_{o}": s["error"][n] for n, o in neurons(c)}
    learn, test = ([r for r in rows if r["phase"] == p] for p in ("learn", "test"))
    s |= {"trials": len(learn), "attempts": sum(r["attempted"] for r in learn)}
    s["contacts"] = sum(r["success"] is False for r in learn)
    if at_switch:  # the body before the switch, then each approach since
        body = c.robot_body
        before = scene_class(body)(0.4, 0, head_extension_m=c.head_extension_m, body=body)
        t0 = {n: truth(before, o) for n, o in neurons(c)}
        s["before_switch"] = _errors(at_switch[0], t0, c.adopt_tolerance)
        after = [tuple(r[f"v_th_{o}"] for o in c.options) for r in learn[c.switch_helmet_at :]]
        at = {v: learned_clearances(model, c, np.array(v)) for v in set(after)}
        for n, o in neurons(c):
            learned_after = [at[v][n] for v in after]
            s[f"approaches_to_adopt_{o}"] = first_within(learned_after, true[n], c.adopt_tolerance)
    at_h = [[r for r in test if abs(r["lintel_m"] - h) < 1e-9] for h in c.test_heights]
    for o in c.options:
        s[f"attempt_fraction_{o}"] = [
            float(np.mean([r["neuron"] == f"passes_{o}" for r in a])) for a in at_h
        ]
        s[f"contact_fraction_{o}"] = [
            float(np.mean([r["neuron"] == f"passes_{o}" and r["success"] is False for r in a]))
            for a in at_h
        ]
    # The same as counts keyed by the test height in whole mm (scalars, for a sweep's table).
    mm = [f"{1000 * h:.0f}" for h in c.test_heights]
    s["approaches_by_mm"] = {k: len(a) for k, a in zip(mm, at_h, strict=True)}
    for o in c.options:
        took = [[r for r in a if r["neuron"] == f"passes_{o}"] for a in at_h]
        s[f"attempts_{o}_by_mm"] = {k: len(a) for k, a in zip(mm, took, strict=True)}
        s[f"contacts_{o}_by_mm"] = {
            k: sum(r["success"] is False for r in a) for k, a in zip(mm, took, strict=True)
        }
    lo, hi = c.lintel_range_m  # the fields, or the body's
    return s | {
        "lintel_min_m": lo,
        "lintel_max_m": hi,
        "test_heights_m": c.test_heights.tolist(),
        "v_th_final": dict(model.v_th),
        "engine": model.network.engine,
    }


#: The trial columns of an opening run's NWB file, with their descriptions.
NWB_TRIAL_COLUMNS = {
    "phase": "learn or test",
    "lintel_m": "lintel height, m (ground truth, not used)",
    "k": "decoded k = D/E",
    "attempted": "whether the robot passed",
    "success": "1 no contact, 0 contact, NaN no pass",
    "outcome": "Eq. 3's Outcome",
}


def nwb_content(rows, decisions, pb, body=None, passes=PASS):
    """An opening run for :func:`cx_bodysize.io.write_nwb`: one trial per lintel
    (``NWB_TRIAL_COLUMNS``), the spikes of the PB and the neurons of ``passes``, and their
    V_th after each lintel."""
    return robot_nwb(
        rows,
        decisions,
        NWB_TRIAL_COLUMNS,
        tuple(f"passes_{o}" for o in passes),
        pb.n,
        pb.dt_ms / 1e3,
        series={f"V_th_{o}": (f"v_th_{o}", f"V_th of passes_{o} (Eq. 3)") for o in passes},
        description="a simulated side-view {body} (robot_bridge.opening, pymunk) run by "
        "cx_bodysize",
        body=body,
    )


def _figures(s: dict, rows: list, c: OpeningConfig) -> dict:
    from cx_bodysize.plotting import new_figure, plot_threshold

    def threshold():
        fig, ax = new_figure(figsize=(6, 3.2))
        for o in c.options:
            trace = [r[f"v_th_{o}"] for r in rows if r["phase"] == "learn"]
            plot_threshold(trace, ax=ax, label=f"passes_{o}")
        if c.switch_helmet_at:
            ax.axvline(c.switch_helmet_at, color="k", ls="--", lw=1)
        return fig

    def curves():
        fig, ax = new_figure(figsize=(6, 3.4))
        h = 100 * c.test_heights
        for o, col in zip(c.options, ("tab:blue", "tab:orange"), strict=False):
            ax.plot(h, s[f"attempt_fraction_{o}"], "o-", color=col, label=f"{o}: attempted")
            ax.plot(h, s[f"contact_fraction_{o}"], "x--", color=col, label=f"{o}: contact")
        ax.set(xlabel="lintel height (cm)", ylabel="fraction of approaches", ylim=(-0.03, 1.03))
        ax.legend(fontsize=7)
        return fig

    return {"threshold": threshold, "curves": curves}


#: The registered experiment (entry point ``opening`` of ``cx_bodysize.experiments``).
EXPERIMENT = register(OpeningExperiment())
