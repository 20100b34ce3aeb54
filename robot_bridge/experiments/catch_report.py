"""The catch trials' parts of the generated documentation pages: on ``docs/reproduction.md``
the seed-0 runs with and without the tool, the learned reach on every seed
(``docs/data/reach.csv``), tool adoption (``adoption.csv``, ``tool_removed.csv``), what is
not reproduced and where we differ from the paper; on ``docs/robot.md`` the body's reach
per tool and where the camera's image sizes and angles change the loop.

The report module of ``CatchExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what a
report module is, and why the experiment names it rather than importing it). The figures
the prose quotes are measured here on noise-free scenes (:func:`robot_figures`,
:func:`distance_at_px`, :func:`sign_flip_m`), never typed.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.pages import PageFigure, PageInputs, PageSection, k_per_mV
from cx_bodysize.report_format import f2, f3, pct, pct1, seeds_of, table
from cx_bodysize.validation import upgrade
from robot_bridge.bodies import DarwinOPParams
from robot_bridge.experiments.common import PAPER
from robot_bridge.kinematics import reach_near_posture
from robot_bridge.loop import network_angles
from robot_bridge.scene import CatchScene
from robot_bridge.tasks.catch import CatchConfig, LoopParams

__all__ = [
    "STEP_TOOLS_M",
    "K_SPAN_M",
    "distance_at_px",
    "eq3_step",
    "robot_figures",
    "robot_k",
    "sign_flip_m",
]

#: The tools of the reach sweep whose boundaries the step of Eq. 3 is measured at (m).
STEP_TOOLS_M = (0.0, 0.06, 0.12)

#: Half the span (m) over which k(d) is differenced at a reach: the body's k(d) is not
#: smooth (the head tracks the ball), so a local slope would be noisy.
K_SPAN_M = 0.04


def robot_k(tool_m: float, distance_m: float) -> float:
    """k = D/E of one noise-free parallax acquisition (Eq. 1) of a ball ``distance_m`` (m)
    from the toes of a robot with a ``tool_m`` (m) tool; NaN outside the network's angles."""
    scene = CatchScene(tool_m, distance_m, seed=0, step_noise=0.0)
    angles = network_angles(*scene.acquire_parallax()[:2])
    if angles is None:
        return math.nan
    alpha, beta = angles
    return math.sin(alpha) / math.sin(beta - alpha)


def _standing_px(distance_m: float) -> float:
    scene = CatchScene(0.0, distance_m, seed=0, step_noise=0.0)
    scene.stand()
    return float(scene.look().size_px)


def distance_at_px(size_px: float, lo: float = 0.1, hi: float = 1.5) -> float:
    """The toe-to-ball distance (m, to 1 mm) at which the standing robot's noise-free image
    of the ball is ``size_px`` (px) tall, by bisection (the image shrinks with distance)."""
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _standing_px(mid) > size_px else (lo, mid)
    return 0.5 * (lo + hi)


def sign_flip_m(tool_m: float = 0.0, lo: float = 0.1, hi: float = 0.3) -> float:
    """The toe-to-ball distance (m, to 1 mm) below which the ball lies on the far side of the
    camera's displacement line (both signed angles negative), by bisection."""
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        alpha = CatchScene(tool_m, mid, seed=0, step_noise=0.0).acquire_parallax()[0]
        lo, hi = (mid, hi) if alpha < 0 else (lo, mid)
    return 0.5 * (lo + hi)


@functools.lru_cache(maxsize=1)
def robot_figures() -> dict:
    """The robot's figures that the prose quotes, measured on noise-free scenes: where the
    loop's image-size settings lie (m from the toes), the k there, and per tool of
    ``STEP_TOOLS_M`` the ground distance (m) per unit of k at its true reach."""
    loop = LoopParams()
    far = distance_at_px(loop.min_ball_px)
    m_per_k, reach_m = {}, {}
    for tool in STEP_TOOLS_M:
        reach = reach_m[tool] = CatchScene(tool, 0.3, seed=0, step_noise=0.0).true_reach_m()
        dk = robot_k(tool, reach + K_SPAN_M) - robot_k(tool, reach - K_SPAN_M)
        m_per_k[tool] = 2 * K_SPAN_M / dk
    return {
        "min_ball_px": loop.min_ball_px,
        "min_ball_m": far,
        "min_ball_k": robot_k(0.0, far),
        "near_ball_px": loop.near_ball_px,
        "near_ball_m": distance_at_px(loop.near_ball_px),
        "m_per_k": m_per_k,
        "reach_m": reach_m,
    }


def eq3_step(delta_v_th: float, k_per_mv: float) -> tuple[float, float, float, float]:
    """One step of Eq. 3 (``delta_v_th``, mV) as a move of the robot's boundary, given how
    far the boundary moves in k per mV (``k_per_mv``, k per mV: :func:`~cx_bodysize.pages.k_per_mV`):
    in k, the least and most ground distance (m) at the reaches of ``STEP_TOOLS_M``, and the
    largest fraction of a reach it is."""
    rf = robot_figures()
    dk = k_per_mv * delta_v_th
    metres = {tool: dk * v for tool, v in rf["m_per_k"].items()}
    largest = max(metres[tool] / rf["reach_m"][tool] for tool in metres)
    return dk, min(metres.values()), max(metres.values()), largest


def _paper(i: PageInputs) -> tuple:
    t, n = i.summary("catch_tool"), i.summary("catch_no_tool")
    paper_t, paper_n = t["paper"], n["paper"]
    # The paper's dV_th, inferred (our reading): its settled V_th over its failed attempts.
    paper_failed_t = paper_t["trials"] - paper_t["balls"]
    paper_failed_n = paper_n["trials"] - paper_n["balls"]
    paper_dv = paper_t["v_th_final"] / paper_failed_t
    return t, n, paper_t, paper_n, paper_failed_t, paper_failed_n, paper_dv


def _catch_trials(i: PageInputs) -> list[str]:
    t, n, paper_t, paper_n, paper_failed_t, paper_failed_n, paper_dv = _paper(i)
    cfg = t["config"]
    tool_cm = f"{100 * cfg['tool_length_m']:.0f} cm"
    return [
        "## Catch trials (Section IV, Fig. 5 and 8), seed 0",
        "",
        f"The same sequence of {cfg['balls']} balls with and without the tool, V_th from "
        f"{t['v_th_start']:g}, a camera with {cfg['centroid_noise_px']:g} px of centroid noise; "
        "after learning "
        "the frozen model is tested on distances of "
        f"{t['config']['test_lo_m']:.2f}-{t['config']['test_hi_m']:.2f} m (`results/catch_tool/`, "
        "`results/catch_no_tool/`).",
        "",
        "**Trials, as the paper counts them: our reading.** The paper does not define a trial "
        "or give its dV_th. Its V_th changes only after a catching action, and its counts fit "
        f"reading a trial as one catching attempt: with the tool, {paper_t['trials']} trials for "
        f"{paper_t['balls']} balls are {paper_t['balls']} catches and {paper_failed_t} failed "
        f"attempts, and {paper_failed_t} steps of {paper_dv:.2f} make its settled V_th of "
        f"{paper_t['v_th_final']:g}; without, {paper_n['trials']} trials are {paper_n['balls']} "
        f"catches and {paper_failed_n} failures, {paper_failed_n} x {paper_dv:.2f} = "
        f"{paper_failed_n * paper_dv:.1f} against its {paper_n['v_th_final']:g} (the paper's "
        'figures, `robot_bridge.experiments.common.PAPER`; docs/model.md, "Readings of the '
        'paper"). Ours are counted the same way (`attempts`); the parallax decisions '
        "(`trials`, one per row of `trials.csv`) include the approaches of a silent neuron as "
        "well.",
        "",
        *table(
            [
                "quantity",
                f"ours, {tool_cm} tool",
                "paper, tool (Fig. 5)",
                "ours, no tool",
                "paper, no tool (Fig. 8)",
            ],
            [
                [
                    "balls caught",
                    t["balls_caught"],
                    paper_t["balls"],
                    n["balls_caught"],
                    paper_n["balls"],
                ],
                [
                    "catching attempts (the paper's trials)",
                    t["attempts"],
                    paper_t["trials"],
                    n["attempts"],
                    paper_n["trials"],
                ],
                ["parallax decisions", t["trials"], "-", n["trials"], "-"],
                [
                    "V_th at the end (mV)",
                    f2(t["v_th_final"]),
                    paper_t["v_th_final"],
                    f2(n["v_th_final"]),
                    paper_n["v_th_final"],
                ],
                [
                    "last change of V_th, at decision",
                    t["last_change_trial"],
                    "-",
                    n["last_change_trial"],
                    "-",
                ],
                [
                    "incorrect attempts (V_th + dV_th each)",
                    t["outcomes"].get("incorrect_attempt", 0),
                    "-",
                    n["outcomes"].get("incorrect_attempt", 0),
                    "-",
                ],
                [
                    "incorrect give-ups (V_th - dV_th each)",
                    t["outcomes"].get("incorrect_give_up", 0),
                    "-",
                    n["outcomes"].get("incorrect_give_up", 0),
                    "-",
                ],
                [
                    "true reach (m)",
                    f3(t["true_reach_m"]),
                    paper_t["reach_m"],
                    f3(n["true_reach_m"]),
                    paper_n["reach_m"],
                ],
                ["learned reach (m)", f3(t["learned_reach_m"]), "-", f3(n["learned_reach_m"]), "-"],
                [
                    "learned reach error",
                    pct1(t["learned_reach_error"]),
                    "-",
                    pct1(n["learned_reach_error"]),
                    "-",
                ],
                [
                    "learned boundary k = D/E",
                    f2(t["learned_reach_k"]),
                    "-",
                    f2(n["learned_reach_k"]),
                    "-",
                ],
                [
                    "test accuracy of the frozen model",
                    f2(t["test_accuracy"]),
                    "-",
                    f2(n["test_accuracy"]),
                    "-",
                ],
            ],
        ),
        "",
        f"V_th ends {'larger' if n['v_th_final'] > t['v_th_final'] else 'not larger'} without the tool than "
        f"with it, {'as' if n['v_th_final'] > t['v_th_final'] else 'unlike'} in the paper; the tool adds "
        f"{f3(t['true_reach_m'] - n['true_reach_m'])} m of reach (paper: "
        f"{paper_t['reach_m'] - paper_n['reach_m']:.2f} m, from {paper_n['reach_m']:.2f} to "
        f"{paper_t['reach_m']:.2f} m).",
        "",
        "![V_th with and without the tool](img/reproduce_threshold.png)",
        "",
        "*V_th decision by decision (cf. Fig. 5b and 8b); dotted: the paper's settled values. A "
        "copy of `results/threshold_tool_vs_no_tool.png`.*",
        "",
    ]


def _reach_rows(t) -> list[list]:
    rows = []
    for tool, g in t.groupby("tool_length_m"):
        err = g["learned_reach_error"].astype(float)
        rows.append(
            [
                f"{100 * tool:.0f} cm",
                len(g),
                pct(np.mean(err.abs() <= 0.10)),
                pct1(err.abs().median()),
                f"{pct1(err.min())} to {pct1(err.max())}",
                f3(g["true_reach_m"].iloc[0]),
                f2(g["v_th_final"].median()),
                f"{g['attempts'].median():.0f}",
                f"{g['trials'].median():.0f}",
                f"{g['balls_caught'].min():.0f}",
            ]
        )
    return rows


REACH_HEADER = [
    "tool",
    "runs",
    "within 10%",
    "median abs. error",
    "range of errors",
    "true reach (m)",
    "median V_th (mV)",
    "median attempts",
    "median decisions",
    "fewest balls caught",
]


def _reach(i: PageInputs) -> list[str]:
    t, fresh = i.table("reach"), i.table("reach_fresh")
    noise = i.sweep_base("reach")["centroid_noise_px"]
    return [
        f"## The learned reach on every seed ({len(set(t['seed']))} seeds, {noise} px camera noise)",
        "",
        f"`cx-bodysize sweep --file sweeps/reach.toml --out sweeps/reach` (seeds {seeds_of(t)}; the "
        "table is `docs/data/reach.csv`). The learned reach is the frozen model's decision boundary "
        "converted to metres through the camera's own k(d).",
        "",
        *table(REACH_HEADER, _reach_rows(t)),
        "",
        f"Seeds {seeds_of(t)} had shown that Eq. 3's earlier step (0.1 mV) left the median error "
        "without the tool over 5% (`git show d5f5d62:docs/data/reach.csv`), before the step was "
        "chosen again on the tuning seeds "
        '(docs/model.md, "Eq. 3\'s step"), so they are not untouched by that choice. Seeds '
        f"{seeds_of(fresh)} had never been run before it: `cx-bodysize sweep --file "
        "sweeps/reach_fresh.toml --out sweeps/reach_fresh` (`docs/data/reach_fresh.csv`, "
        f"{i.sweep_base('reach_fresh')['centroid_noise_px']} px camera noise), its clean check.",
        "",
        *table(REACH_HEADER, _reach_rows(fresh)),
        "",
    ]


def _change(i: PageInputs, name: str) -> str:
    """The tool change of ``sweeps/NAME.toml``, "0 -> 12 cm"."""
    base = i.sweep_base(name)
    return f"{100 * base['tool_length_m']:.0f} -> {100 * base['switch_tool_length_m']:.0f} cm"


def _adoption(i: PageInputs) -> list[str]:
    a, adopt, removed = i.summary("catch_adoption"), i.table("adoption"), i.table("tool_removed")

    def row(name, g):
        att = g["attempts_to_adopt"].astype(float)
        dec = g["trials_to_adopt"].astype(float)
        within60 = np.mean(att.fillna(np.inf) <= 60)
        err = g["learned_reach_error"].astype(float)
        return [
            name,
            len(g),
            pct(within60),
            f"{att.median():.0f}" if att.notna().any() else "-",
            f"{att.max():.0f}" if att.notna().all() else "never, in some",
            f"{dec.median():.0f}" if dec.notna().any() else "-",
            pct(np.mean(err.abs() <= 0.10)),
            pct1(err.abs().median()),
        ]

    sw = a.get("switch") or {}
    base = i.sweep_base("adoption")
    before = base["switch_tool_at_ball"]
    return [
        "## Tool adoption: the lowering branch of Eq. 3",
        "",
        f"Learn without the tool for {before} balls, then take the "
        f"{100 * base['switch_tool_length_m']:.0f} cm tool and go on for "
        f"{base['balls'] - before} more: "
        "V_th must fall (incorrect give-ups, found by exploration) until the learned reach is the "
        "tool's. This is the extension of the body schema that tool use causes in monkeys (Iriki, "
        "Tanaka and Iwamura 1996). The reverse takes the tool away: V_th must rise (incorrect "
        "attempts). `cx-bodysize sweep --file sweeps/adoption.toml` and `sweeps/tool_removed.toml` "
        f"(seeds {seeds_of(adopt)}; `docs/data/adoption.csv`, `docs/data/tool_removed.csv`). Adopted: "
        "the learned reach of the new body within 10% of its true reach; counted in catching "
        "attempts (the paper's trials) and in decisions after the change.",
        "",
        *table(
            [
                "change",
                "runs",
                "adopted within 60 attempts",
                "median attempts to adopt",
                "most attempts to adopt",
                "median decisions to adopt",
                "within 10% at the end",
                "median abs. error at the end",
            ],
            [
                row(f"tool given ({_change(i, 'adoption')})", adopt),
                row(f"tool taken ({_change(i, 'tool_removed')})", removed),
            ],
        ),
        "",
        f"The tables are of a camera with {base['centroid_noise_px']:g} px of centroid noise. "
        f"Seed 0 (`results/catch_adoption/`): V_th {f2(sw.get('v_th_at_switch'))} mV when the tool came, "
        f"{f2(a['v_th_final'])} mV at the end; adopted after {sw.get('attempts_to_adopt', '-')} attempts "
        f"({sw.get('trials_to_adopt', '-')} decisions).",
        "",
        "![V_th with the tool given at the dashed line](img/reproduce_adoption.png)",
        "",
        "*A copy of `results/catch_adoption/threshold.png`.*",
        "",
    ]


def _not_reproduced(i: PageInputs) -> list[str]:
    return [
        "## Not reproduced",
        "",
        "- Fig. 9, the real Darwin-OP: there is no hardware here.",
        "",
    ]


def _paper_step(delta_v_th: float, paper_dv: float) -> str:
    """How the step compares with the one we read in the paper's counts."""
    if abs(delta_v_th - paper_dv) < 1e-9:
        return "the step we read in the paper's counts, in our units"
    return f"against the {paper_dv:.2f} we read in the paper's units"


def _step_column(t) -> str:
    """A tuning table's column of Eq. 3's step: ``plasticity.delta_v_th``, or
    ``delta_v_th`` in a table of before the key moved into ``[config.plasticity]``."""
    return "plasticity.delta_v_th" if "plasticity.delta_v_th" in t.columns else "delta_v_th"


def _step_medians(t) -> str:
    """Per tool, each step's median |error| and median attempts, of a tuning table."""
    parts = []
    for tool, g in t.groupby("tool_length_m"):
        by = g.groupby(_step_column(g))
        err = by["learned_reach_error"].apply(lambda e: e.abs().median())
        att = by["attempts"].median()
        steps = list(err.index)
        parts.append(
            f"{'without the tool' if tool == 0 else f'with the {100 * tool:.0f} cm tool'} "
            + " and ".join(f"{pct1(err[s])}" for s in steps)
            + " median |error|, "
            + " and ".join(f"{att[s]:g}" for s in steps)
            + " attempts"
        )
    return "; ".join(parts)


def _step_tuning(choice, now) -> str:
    """The sentence on how Eq. 3's step was chosen, from ``docs/data/eq3_step_choice.csv``
    (``sweeps/eq3_step_tuning.toml`` at a1c8941, on the body of then: the tuning seeds, two
    steps, with and without the tool), and what the same sweep gives on today's body
    (``docs/data/eq3_step_tuning.csv``)."""
    steps = " and ".join(f"{s:g}" for s in sorted(choice[_step_column(choice)].unique()))
    return (
        f"The step was chosen on the tuning seeds {seeds_of(choice)} alone, on `darwin_op2` "
        "before it took the ROBOTIS OP2 description's masses (`docs/data/eq3_step_choice.csv`: "
        "`cx-bodysize sweep --file sweeps/eq3_step_tuning.toml` at a1c8941; docs/model.md, "
        f'"Eq. 3\'s step"): at {steps} mV, '
        + _step_medians(choice)
        + ". It was not chosen again for the corrected body: Eq. 3's settings are the brain's, "
        "fixed before that body as before ROBOTIS OP3's and Hello Robot Stretch's. On it the "
        "same sweep (`docs/data/eq3_step_tuning.csv`) gives, at "
        f"{' and '.join(f'{s:g}' for s in sorted(now[_step_column(now)].unique()))} mV, "
        + _step_medians(now)
        + "."
    )


def _differences(i: PageInputs) -> list[str]:
    t, n, paper_t, paper_n, paper_failed_t, paper_failed_n, paper_dv = _paper(i)
    # Eq. 3's table (the flat keys of a run made before they moved into it, too).
    cfg = upgrade(CatchConfig, t["config"], warn=False)["plasticity"]
    slope = k_per_mV(i.table("vth_boundary"))
    step_k, step_lo_m, step_hi_m, step_of_reach = eq3_step(cfg["delta_v_th"], slope)
    rf = robot_figures()
    return [
        "## Where we differ, and why",
        "",
        "- **The value V_th settles at.** Ours is in mV of our decision neuron's drive "
        '(docs/model.md, "The decision neuron"): V_th settles where the neuron\'s decision boundary '
        f"meets the body's reach, k = {f2(t['learned_reach_k'])} with the tool and "
        f"{f2(n['learned_reach_k'])} without. Those k depend on the camera geometry of our side-view "
        "robot, which is not the paper's Webots model, and on the drive's scale, which the paper does "
        "not give. So the order of the two values carries over, not the values.",
        f"- **Eq. 3's step, and more attempts.** One step of Eq. 3 here (dV_th = "
        f"{cfg['delta_v_th']:g} mV; {_paper_step(cfg['delta_v_th'], paper_dv)}) moves the "
        f"boundary by {step_k:.2f} in k ({slope:.2f} in k per mV: the slope of "
        "`docs/data/vth_boundary.csv`, `python benchmarks/vth_boundary.py`), "
        f"{100 * step_lo_m:.1f}-{100 * step_hi_m:.1f} cm on the ground at the true reach of the "
        + ", ".join(f"{100 * x:.0f}" for x in STEP_TOOLS_M)
        + f" cm tools (the noise-free camera's k over +-{100 * K_SPAN_M:.0f} cm of each reach, "
        f"by `python docs/generate.py`), at most {pct1(step_of_reach)} of a reach. "
        + _step_tuning(i.table("eq3_step_choice"), i.table("eq3_step_tuning"))
        + (
            " Our V_th settles further from its start than the paper's, in steps no larger, so "
            "it takes more failed attempts than the paper's (above)."
            if t["v_th_final"] > paper_t["v_th_final"] and cfg["delta_v_th"] <= paper_dv + 1e-9
            else ""
        ),
        "- **Exploration.** A silent decision is followed by an exploratory attempt with "
        f"probability {cfg['explore_prob']:g}, but only where the ball looks near (a standing "
        f"image of at least {rf['near_ball_px']:g} px, `LoopParams.near_ball_px`: closer than "
        f"{rf['near_ball_m']:.2f} m from the toes, by `python docs/generate.py` on the "
        "noise-free camera): without it the robot could never find an incorrect give-up, which "
        "Eq. 3 needs and the paper does not say how its robot detected.",
        "- **The reach.** Ours is measured by sweeping the physics of our lumped 2-D robot with the "
        "OP2 description's arm (docs/robot.md).",
        "",
    ]


def _robot_measured(i: PageInputs) -> list[str]:
    """docs/robot.md's "Measured": the body's reach per tool, measured by sweeping its
    physics (noise off)."""
    pb = DEFAULT_PB_PARAMS

    rows, ks = [], []
    reaches = {}
    for tool in (0.0, 0.06, 0.12, 0.16, 0.20):
        scene = CatchScene(tool, 0.3, seed=0, step_noise=0.0)
        reach = scene.true_reach_m()
        reaches[tool] = reach
        scene.place_ball(reach)
        alpha, beta, e = scene.acquire_parallax()
        k = (
            math.sin(abs(alpha)) / math.sin(abs(beta) - abs(alpha))
            if network_angles(alpha, beta)
            else math.nan
        )
        ks.append(k)
        _, dx = reach_near_posture(DarwinOPParams(tool_length_m=tool), 0.09, 0.04)
        rows.append(
            [
                f"{tool:.2f}",
                f3(reach),
                f3(scene.camera_to_ball_m()),
                f3(e),
                f2(k),
                f"{100 * dx:+.1f} cm",
            ]
        )
    return [
        "## Measured",
        "",
        "By `python docs/generate.py` (`CatchScene.true_reach_m()`, and one noise-free parallax "
        "acquisition at the reach boundary):",
        "",
        *table(
            [
                "tool (m)",
                "true reach from the toes (m)",
                "D at the boundary (m)",
                "E at the boundary (m)",
                "k = D/E at the boundary",
                "descent line from the toes",
            ],
            rows,
        ),
        "",
        f"The 12 cm tool adds {f3(reaches[0.12] - reaches[0.0])} m of reach (the paper: "
        f"{100 * PAPER['no_tool']['reach_m']:.0f} to {100 * PAPER['tool']['reach_m']:.0f} cm). "
        + (
            "Every boundary lies"
            if all(pb.k_min < k < pb.k_max for k in ks)
            else "Not every boundary lies"
        )
        + f" inside the network's range of k, {pb.k_min:g}-{pb.k_max:g}.",
        "",
        *_camera_distances(max(reaches.values())),
    ]


def _camera_distances(widest_reach_m: float) -> list[str]:
    """Where the loop's image-size settings and the sign change of the angles lie (against
    the widest reach of the table above, m)."""
    rf = robot_figures()
    beyond = "beyond" if rf["near_ball_m"] > widest_reach_m else "inside"
    rows = [
        [
            f"the pre-filter's `LoopParams.min_ball_px` = {rf['min_ball_px']:g} px (standing)",
            f3(rf["min_ball_m"]),
            f"k = {f2(rf['min_ball_k'])}",
        ],
        [
            f"the exploration gate's `LoopParams.near_ball_px` = {rf['near_ball_px']:g} px "
            "(standing)",
            f3(rf["near_ball_m"]),
            f"nearer, a silent decision may be explored; {beyond} every reach above",
        ],
        *(
            [
                f"the ball crosses the camera's displacement line, {100 * tool:.0f} cm tool",
                f3(sign_flip_m(tool)),
                "nearer, alpha and beta are both negative (`network_angles`)",
            ]
            for tool in (0.0, 0.12)
        ),
    ]
    return [
        "Where the camera's image sizes and angles change the loop, by bisection on "
        "noise-free scenes (`distance_at_px`, `sign_flip_m` in `robot_bridge/experiments/catch_report.py`, run by `python docs/generate.py`):",
        "",
        *table(["what", "distance from the toes (m)", "there"], rows),
        "",
    ]


#: The catch trials' sections: on docs/reproduction.md the seed-0 runs, the learned reach,
#: tool adoption and, closing the page, what is not reproduced and where we differ; on
#: docs/robot.md the measured reach and camera distances.
SECTIONS = (
    PageSection("reproduction.md", _catch_trials, order=20),
    PageSection("reproduction.md", _reach, order=21),
    PageSection("reproduction.md", _adoption, order=22),
    PageSection("reproduction.md", _not_reproduced, order=90),
    PageSection("reproduction.md", _differences, order=91),
    PageSection("robot.md", _robot_measured, title="Measured"),
)
#: The seed-0 runs' figures that docs/reproduction.md shows, copied from the reproduce run.
FIGURES = (
    PageFigure("reproduce_threshold.png", "threshold_tool_vs_no_tool.png"),
    PageFigure("reproduce_events_tool.png", "catch_tool/events.png"),
    PageFigure("reproduce_adoption.png", "catch_adoption/threshold.png"),
)
