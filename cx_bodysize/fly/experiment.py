"""The gap-climbing experiment of Pick & Strauss (2005), run on the body-size circuit.

Six populations of flies (light-reared small and large, dark-reared small and large,
light-reared flies with PB plasticity blocked, dCREB2, and light-reared flies whose PB
output is blocked at test, tetanus toxin) develop, then each fly walks up to gaps of 1.0 to
6.0 mm (0.5 mm steps) several times. At each approach the PB network estimates the far
edge's distance from the parallax of the last E of walking (E and the eye height from the
fly's body) and the decision neuron, with the fly's V_th, decides whether to initiate
climbing. An attempt succeeds when its reach (from the fly's legs and trunk, with motor
noise) spans the gap. An experiment in this package's sense: a function of (config,
seed) that returns a summary and writes ``attempts.csv``, ``development.csv``, figures and,
last, ``summary.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.fly.arena import GapArena
from cx_bodysize.fly.brain import FlyBrain
from cx_bodysize.fly.fly import FlyParams, crossing_probability
from cx_bodysize.fly.rearing import DevelopmentParams, Rearing, approach_speeds, develop
from cx_bodysize.io import to_jsonable
from cx_bodysize.validation import Validated, param

__all__ = [
    "GapConfig",
    "GapSummary",
    "CONDITIONS",
    "ATTEMPT_COLUMNS",
    "DEVELOPMENT_COLUMNS",
    "EXPERIMENT",
    "run_gap",
    "boundary_from_trials",
    "size_effect",
    "FINDINGS",
    "findings",
]

#: Condition name -> (rearing, body-size group). "pb" takes ``GapConfig.pb_blocked_size``.
#: ``pb_blocked`` is the dCREB2 knock-down (no consolidation), ``pb_tnt`` the PB output
#: blocked at test (tetanus toxin).
CONDITIONS: dict[str, tuple[Rearing, str]] = {
    "light_small": (Rearing.LIGHT, "small"),
    "light_large": (Rearing.LIGHT, "large"),
    "dark_small": (Rearing.DARK, "small"),
    "dark_large": (Rearing.DARK, "large"),
    "pb_blocked": (Rearing.PB_BLOCKED, "pb"),
    "pb_tnt": (Rearing.PB_OUTPUT_BLOCKED, "pb"),
}

_DEFAULT_GAPS = tuple(round(1.0 + 0.5 * i, 1) for i in range(11))
#: Bounds of a gap config, checked before any work (the work and memory of a run grow with
#: each): gap widths, test approaches in all, and development decisions in all.
MAX_GAPS = 1000
MAX_TEST_APPROACHES = 1_000_000
MAX_DEVELOPMENT_DECISIONS = 1_000_000

#: Columns of ``attempts.csv``, one row per test approach: the fly's condition, index,
#: rearing, body length (mm), crossing limit (mm, its median reach) and V_th (``v_th``, mV);
#: the gap (mm), the trial, the baseline E (mm), Eq. 1's k, the PB's k (``k``), whether it
#: attempted and whether it crossed. The robot tables' names (before 0.2.0 ``v_th_mV``,
#: ``k_est`` and ``attempt``: :func:`cx_bodysize.io.read_table` reads those still).
ATTEMPT_COLUMNS = [
    "condition",
    "fly",
    "rearing",
    "body_length_mm",
    "limit_mm",
    "v_th",
    "gap_mm",
    "trial",
    "baseline_mm",
    "k_eq1",
    "k",
    "attempted",
    "success",
]
#: Columns of ``development.csv``, one row per development decision: condition, fly, round,
#: gap (mm), baseline E (mm), the PB's k, fired, explored, crossed, the Outcome value and
#: V_th (mV) after the round (before 0.2.0 ``k_est``, ``explored`` and ``v_th_mV``).
DEVELOPMENT_COLUMNS = [
    "condition",
    "fly",
    "round",
    "gap_mm",
    "baseline_mm",
    "k",
    "fired",
    "explore",
    "success",
    "outcome",
    "v_th",
]


@dataclass(frozen=True)
class GapConfig(Validated):
    """What the gap experiment runs.

    Attributes
    ----------
    flies : int, in [1, 10000]
        Flies per condition, each with its own seed.
    test_trials : int, in [1, 1000]
        Approaches per fly and gap in the test.
    gaps_mm : tuple of float, mm
        Tested gap widths, strictly increasing (Pick & Strauss 2005: 1.0 to 6.0 in 0.5 steps),
        at most ``MAX_GAPS``. The test's approaches (six conditions x flies x gaps x
        test_trials) are at most ``MAX_TEST_APPROACHES``, and development's decisions (six
        conditions x flies x ``development.trials``) at most ``MAX_DEVELOPMENT_DECISIONS``:
        a config past a bound is refused with its size before any work.
    small_body_mm, large_body_mm : float, mm
        Mean body length of small and large flies (about 15% apart, around 2.5 mm).
    body_sd_mm : float, mm, >= 0
        Spread of body length within a group (normal, truncated at half the mean).
    pb_blocked_size : {"small", "large"}
        Body-size group of both PB-blocked populations (small: compare with light_small,
        which differs only in the block).
    fly : FlyParams
        Everything of the fly but its body length (its proportions, step frequency,
        integration time, motor noise).
    arena : GapArena
        Where the fixated far-edge corner lies.
    development : DevelopmentParams
        Development rounds, gaps met, Eq. 3 and the innate V_th.
    """

    flies: int = param(40, ge=1, le=10_000)
    test_trials: int = param(3, ge=1, le=1000)
    gaps_mm: tuple = param(_DEFAULT_GAPS, gt=0, min_items=1, increasing=True)  # mm
    small_body_mm: float = param(2.33, gt=0)  # mm
    large_body_mm: float = param(2.67, gt=0)  # mm
    body_sd_mm: float = param(0.04, ge=0)  # mm
    pb_blocked_size: str = param("small", choices=("small", "large"))
    fly: FlyParams = field(default_factory=FlyParams)
    arena: GapArena = field(default_factory=GapArena)
    development: DevelopmentParams = field(default_factory=DevelopmentParams)

    def _check(self) -> None:
        n_c = len(CONDITIONS)
        if len(self.gaps_mm) > MAX_GAPS:
            raise self.fail(f"needs at most {MAX_GAPS:,} gaps_mm, got {len(self.gaps_mm):,}")
        approaches = n_c * self.flies * len(self.gaps_mm) * self.test_trials
        if approaches > MAX_TEST_APPROACHES:
            raise self.fail(
                f"has a test of {approaches:,} approaches ({n_c} conditions x {self.flies} flies "
                f"x {len(self.gaps_mm)} gaps x {self.test_trials} test_trials); "
                f"at most {MAX_TEST_APPROACHES:,}"
            )
        decisions = n_c * self.flies * self.development.trials
        if decisions > MAX_DEVELOPMENT_DECISIONS:
            raise self.fail(
                f"has a development of {decisions:,} decisions ({n_c} conditions x {self.flies} "
                f"flies x {self.development.trials} development.trials); "
                f"at most {MAX_DEVELOPMENT_DECISIONS:,}"
            )
        if not self.small_body_mm < self.large_body_mm:
            raise self.fail(
                "needs small_body_mm < large_body_mm, got "
                f"small_body_mm={self.small_body_mm!r}, large_body_mm={self.large_body_mm!r}"
            )
        if not self.body_sd_mm <= 0.2 * self.small_body_mm:
            raise self.fail(
                f"needs body_sd_mm <= 0.2 small_body_mm, got body_sd_mm={self.body_sd_mm!r}"
            )

    def body_mm(self, group: str) -> float:
        """Mean body length (mm) of group "small", "large" or "pb" (the PB-blocked flies)."""
        if group == "pb":
            group = self.pb_blocked_size
        return {"small": self.small_body_mm, "large": self.large_body_mm}[group]


def boundary_from_trials(gap_mm, attempt, *, ridge: float = 1e-3, iterations: int = 50) -> float:
    """The 50% decision boundary (mm): a logistic fit of attempt against gap width.

    Parameters
    ----------
    gap_mm : array_like of float, mm, shape (n,)
    attempt : array_like of bool, shape (n,)
    ridge : float
        A weak penalty on the coefficients (keeps the fit finite when attempts and
        give-ups are perfectly separated).

    Returns
    -------
    float, mm
        The gap at which the fitted attempt probability is 0.5; NaN if the fitted rate
        does not fall with the gap or all decisions are alike.
    """
    g = np.asarray(gap_mm, dtype=float).ravel()
    y = np.asarray(attempt, dtype=float).ravel()
    if g.shape != y.shape or g.size == 0:
        raise ValueError(
            f"gap_mm and attempt must have one non-zero length, got {g.size} and {y.size}"
        )
    if y.min() == y.max():
        return math.nan
    centre, scale = g.mean(), g.std() or 1.0
    x = np.column_stack([np.ones_like(g), (g - centre) / scale])
    b = np.zeros(2)
    for _ in range(iterations):  # Newton's method (IRLS) on the penalised log-likelihood
        p = 0.5 * (1 + np.tanh(0.5 * (x @ b)))
        grad = x.T @ (y - p) - ridge * y.size * b
        hess = (x * (p * (1 - p))[:, None]).T @ x + ridge * y.size * np.eye(2)
        step = np.linalg.solve(hess, grad)
        b += step
        if np.max(np.abs(step)) < 1e-10:
            break
    if not b[1] < 0:
        return math.nan
    return float(centre - scale * b[0] / b[1])


def size_effect(small: dict, large: dict) -> dict:
    """How much body size shapes the decisions of one rearing: large against small flies.

    Parameters
    ----------
    small, large : dict
        Two conditions of a gap summary (``gaps_mm``, ``attempt_rate``, ``boundary_mm``,
        ``limit_mm``, ``body_length_mm``).

    Returns
    -------
    dict
        ``attempt_shift_mm`` (mm): the area between the two attempt-rate curves over the
        tested gaps, large minus small (trapezoids); for two step-like curves it is the
        distance between their boundaries, and it stays defined when a boundary lies
        beyond the tested gaps. ``boundary_ratio``: large over small 50% boundary, NaN
        unless both lie inside the tested gaps. ``limit_ratio`` and ``body_ratio``: large
        over small crossing limit and body length.
    """
    gaps = np.asarray(small["gaps_mm"], dtype=float)
    diff = np.asarray(large["attempt_rate"], dtype=float) - np.asarray(
        small["attempt_rate"], dtype=float
    )
    shift = float(np.sum(0.5 * (diff[1:] + diff[:-1]) * np.diff(gaps))) if gaps.size > 1 else 0.0
    bs, bl = small["boundary_mm"], large["boundary_mm"]
    inside = all(b is not None and math.isfinite(b) and gaps[0] <= b <= gaps[-1] for b in (bs, bl))
    return {
        "attempt_shift_mm": shift,
        "boundary_ratio": bl / bs if inside else math.nan,
        "limit_ratio": large["limit_mm"] / small["limit_mm"],
        "body_ratio": large["body_length_mm"] / small["body_length_mm"],
    }


#: The findings of Section II the gap experiment measures, each as ``docs/fly.md`` states
#: it and :func:`findings` checks it.
FINDINGS = {
    "light_avoid_impossible": "light-reared flies attempt gaps well inside their reach "
    "(<= 0.8 limit) in >= 80% and gaps 1 mm beyond it in <= 10% of approaches",
    "light_size_shapes_decision": "the light-reared boundaries differ by 0.5-1.5 times the "
    "body sizes' difference (large over small)",
    "failures_peak_at_limit": "light-reared flies' failures peak within one gap step of "
    "their crossing limit",
    "dark_no_size_effect": "dark-reared small and large flies' attempt curves differ by less "
    "than a quarter of the light-reared flies' size effect",
    "dark_overestimate": "dark-reared flies attempt >= 80% of the gaps beyond their limit, "
    "more than light-reared flies of their size",
    "dcreb2_overestimate": "dCREB2 flies attempt the gaps beyond their limit at least 0.3 "
    "more often than light-reared flies of their size",
    "tnt_gap_ignored": "with PB output blocked at test the attempt rate varies by at most "
    "0.1 over the tested gaps",
}


def findings(conditions: dict, size_effects: dict, *, top_gap_mm: float) -> dict:
    """Whether one run's measurements show each finding of :data:`FINDINGS`.

    Parameters
    ----------
    conditions, size_effects : dict
        As in :class:`GapSummary`.
    top_gap_mm : float, mm
        The widest gap tested.

    Returns
    -------
    dict of str to bool
        By the keys of :data:`FINDINGS`. Only measured numbers enter.
    """
    c = conditions

    def rate(cond, where):
        g = np.asarray(cond["gaps_mm"], dtype=float)
        r = np.asarray(cond["attempt_rate"], dtype=float)
        m = where(g, cond["limit_mm"])
        return r[m] if m.any() else np.array([math.nan])

    def light_like(cond):
        return next(
            v
            for k, v in c.items()
            if k.startswith("light_") and v["body_length_mm"] == cond["body_length_mm"]
        )

    lights = [c["light_small"], c["light_large"]]
    darks = [c["dark_small"], c["dark_large"]]
    light, dark = size_effects["light"], size_effects["dark"]
    ratio, body = light["boundary_ratio"], light["body_ratio"]
    avoid = all(
        np.all(rate(x, lambda g, lim: g <= 0.8 * lim) >= 0.8)
        and np.all(rate(x, lambda g, lim: g >= lim + 1.0) <= 0.1)
        for x in lights
    ) and any(x["limit_mm"] + 1.0 <= top_gap_mm for x in lights)
    beyond = [x["attempt_rate_beyond_limit"] for x in darks]
    pb = c["pb_blocked"]
    return {
        "light_avoid_impossible": bool(avoid),
        "light_size_shapes_decision": bool(
            math.isfinite(ratio) and 1 + 0.5 * (body - 1) <= ratio <= 1 + 1.5 * (body - 1)
        ),
        "failures_peak_at_limit": bool(
            all(abs(x["failure_peak_mm"] - x["limit_mm"]) <= 0.5 + 1e-9 for x in lights)
        ),
        "dark_no_size_effect": bool(
            light["attempt_shift_mm"] > 0
            and abs(dark["attempt_shift_mm"]) < 0.25 * light["attempt_shift_mm"]
        ),
        "dark_overestimate": bool(
            all(
                b >= 0.8 and b > light_like(x)["attempt_rate_beyond_limit"]
                for b, x in zip(beyond, darks, strict=True)
            )
        ),
        "dcreb2_overestimate": bool(
            pb["attempt_rate_beyond_limit"] >= light_like(pb)["attempt_rate_beyond_limit"] + 0.3
        ),
        "tnt_gap_ignored": bool(c["pb_tnt"]["attempt_rate_range"] <= 0.1),
    }


def _population(config: GapConfig, seed: int):
    """Flies, rearings, generators and condition names, condition by condition."""
    root = np.random.SeedSequence(seed)
    flies, rearings, rngs, names = [], [], [], []
    for cond_seq, (name, (rearing, group)) in zip(
        root.spawn(len(CONDITIONS)), CONDITIONS.items(), strict=True
    ):
        mean = config.body_mm(group)
        for fly_seq in cond_seq.spawn(config.flies):
            rng = np.random.default_rng(fly_seq)
            body = max(rng.normal(mean, config.body_sd_mm), 0.5 * mean)
            flies.append(config.fly.with_body_length(body))
            rearings.append(rearing)
            rngs.append(rng)
            names.append(name)
    return flies, rearings, rngs, names


@dataclass(frozen=True, kw_only=True)
class GapSummary(Summary):
    """The summary of a ``gap`` run (``summary.json``), besides the run's fields.

    Attributes
    ----------
    engine : str
        The engine that ran the flies' brains.
    baseline_mm : float, mm
        The mean parallax baseline E.
    k_tested : list of float
        The k = D/E of the narrowest and the widest gap tested, at the mean baseline.
    innate_v_th_mV : float, mV
        V_th before development.
    n_flies : int
        Flies per condition.
    n_decisions : int
        Decisions made in all (development and test).
    development_s : float, s
        Wall time of the development phase.
    conditions : dict
        By condition (``light_small``, ...): its rearing; the nominal fly's body length,
        limit (its median reach), step length, eye height and baseline E (mm) and walking
        speed (mm/s); the gaps (mm), attempt and success rates, failures and approaches per
        gap, the failure peak (NaN without failures), the attempt rate beyond the limit,
        the range of the attempt rate over the gaps, the crossing probability, the widest
        crossable gap and the decision boundary (mm), and V_th's mean and SD (mV) after
        development (``docs/outputs.md``).
    size_effects : dict
        ``light`` and ``dark``: the size effect of that rearing (:func:`size_effect`).
    findings : dict
        Each finding of ``docs/fly.md`` and whether this run's measurements show it
        (:func:`findings`).
    """

    engine: str
    baseline_mm: float
    k_tested: list
    innate_v_th_mV: float
    n_flies: int
    n_decisions: int
    development_s: float
    conditions: dict
    size_effects: dict
    findings: dict


class GapExperiment(Experiment):
    """Drosophila gap climbing under six conditions of rearing and PB block (``cx-bodysize gap``)."""

    name = "gap"
    config_type = GapConfig
    title = "Drosophila gap climbing: light- and dark-reared, small and large, PB blocked two ways (Section II)"
    order = 40
    docs_report = "cx_bodysize.fly.report"
    tables = {"attempts": tuple(ATTEMPT_COLUMNS), "development": tuple(DEVELOPMENT_COLUMNS)}
    summary_type = GapSummary
    #: The figures a sweep sums up: each condition's 50% boundary (mm).
    key_figures = tuple(f"conditions.{name}.boundary_mm" for name in CONDITIONS)
    nwb = True

    def run(self, config: GapConfig, seed: int, ctx: RunContext) -> Result:
        """Develop the six populations of flies and test them on the gaps (see :func:`run_gap`)."""
        t0 = time.perf_counter()
        brain = FlyBrain(engine=ctx.engine)
        flies, rearings, rngs, names = _population(config, seed)
        dev = develop(
            brain, config.arena, flies, rearings, rngs, config.development, progress=ctx.progress
        )
        t_dev = time.perf_counter() - t0

        # The test: every fly approaches every gap test_trials times; one batched run for all.
        gaps = np.asarray(config.gaps_mm)
        n, n_g, n_t = len(flies), gaps.size, config.test_trials
        baseline = np.empty((n, n_g, n_t))
        reach = np.empty((n, n_g, n_t))
        for i, (fly, rng) in enumerate(zip(flies, rngs, strict=True)):
            baseline[i] = (
                approach_speeds(fly, rng.standard_normal((n_g, n_t))) * fly.integration_time_s
            )
            reach[i] = fly.attempt_reach_mm(rng.standard_normal((n_g, n_t)))
        eyes = np.broadcast_to(
            np.array([f.eye_height_mm for f in flies])[:, None, None], baseline.shape
        )
        gap_b = np.broadcast_to(gaps[None, :, None], baseline.shape)
        alpha, beta = config.arena.angles(gap_b, baseline, eyes)
        v_th_b = np.broadcast_to(dev.v_th[:, None, None], baseline.shape)
        fired, k_est = brain.decide(alpha.ravel(), beta.ravel(), v_th_b.ravel())
        attempt = fired.reshape(baseline.shape)
        k_est = k_est.reshape(baseline.shape)
        # PB output blocked at test: the PB still measures, but its winner does not reach
        # the decision neuron, which decides on its bias and I_A = -g_A V_th alone.
        cut = np.array([not r.pb_output_at_test for r in rearings], dtype=bool)
        if cut.any():
            attempt[cut] = brain.decide_dark(v_th_b[cut].ravel()).reshape(attempt[cut].shape)
        success = attempt & (reach >= gap_b)
        p_cross = crossing_probability(
            gaps[None, :],
            np.array([f.reach_mm for f in flies])[:, None],
            np.array([f.reach_sd_mm for f in flies])[:, None],
        )  # (n, n_g)

        names_a = np.asarray(names)
        conditions = {}
        for name, (rearing, group) in CONDITIONS.items():
            m = names_a == name
            a, s = attempt[m], success[m]
            approaches = a.shape[0] * n_t
            fly_nominal = config.fly.with_body_length(config.body_mm(group))
            mean_p = p_cross[m].mean(axis=0)
            crossable = gaps[mean_p >= 0.5]
            failures = (a & ~s).sum(axis=(0, 2))
            beyond = gaps > fly_nominal.limit_mm
            rate = a.sum(axis=(0, 2)) / approaches
            conditions[name] = {
                "rearing": rearing.value,
                "body_length_mm": fly_nominal.body_length_mm,
                "limit_mm": fly_nominal.limit_mm,
                "step_length_mm": fly_nominal.step_length_mm,
                "walking_speed_mm_s": fly_nominal.walking_speed_mm_s,
                "baseline_mm": fly_nominal.baseline_mm,
                "eye_height_mm": fly_nominal.eye_height_mm,
                "gaps_mm": gaps,
                "attempt_rate": rate,
                "success_rate": s.sum(axis=(0, 2)) / approaches,
                "failures": failures,
                "approaches": np.full(n_g, approaches),
                "failure_peak_mm": float(gaps[int(np.argmax(failures))])
                if failures.any()
                else math.nan,
                "attempt_rate_beyond_limit": float(a[:, beyond].mean())
                if beyond.any()
                else math.nan,
                "attempt_rate_range": float(rate.max() - rate.min()),
                "crossing_probability": mean_p,
                "widest_crossable_mm": float(crossable.max()) if crossable.size else math.nan,
                "boundary_mm": boundary_from_trials(np.broadcast_to(gap_b[m], a.shape), a),
                "v_th_mV_mean": float(dev.v_th[m].mean()),
                "v_th_mV_sd": float(dev.v_th[m].std()),
                # The same as counts keyed by the gap in whole um (scalars, for a sweep's table).
                "attempts_by_um": _by_um(gaps, a.sum(axis=(0, 2))),
                "failures_by_um": _by_um(gaps, failures),
                "approaches_per_gap": int(approaches),
            }
        size_effects = {
            rearing: size_effect(conditions[f"{rearing}_small"], conditions[f"{rearing}_large"])
            for rearing in ("light", "dark")
        }
        mean_e = config.fly.baseline_mm
        k_lo, k_hi = config.arena.k(gaps[[0, -1]], mean_e, config.fly.eye_height_mm)
        summary = GapSummary(
            engine=brain.engine,
            baseline_mm=mean_e,
            k_tested=[float(k_lo), float(k_hi)],
            innate_v_th_mV=config.development.innate_v_th_mV,
            n_flies=n,
            n_decisions=int(attempt.size + np.isfinite(dev.gap_mm).sum()),
            development_s=t_dev,
            conditions=to_jsonable(conditions),
            size_effects=to_jsonable(size_effects),
            findings=findings(conditions, size_effects, top_gap_mm=float(gaps[-1])),
        )
        _write_rows(
            ctx, names, flies, rearings, dev, gaps, baseline, config, k_est, attempt, success
        )
        limits_mm = {
            g: config.fly.with_body_length(config.body_mm(g)).limit_mm for g in ("small", "large")
        }
        history = {name: dev.v_th_history[:, names_a == name] for name in CONDITIONS}

        def curves(key):
            def draw():
                from cx_bodysize.plotting import new_figure, plot_gap_curves

                fig, ax = new_figure(figsize=(6, 4))
                plot_gap_curves(conditions, key, limits_mm=limits_mm, ax=ax)
                ax.set_title("Drosophila gap climbing on the body-size circuit")
                return fig

            return draw

        def development_figure():
            from cx_bodysize.plotting import new_figure, plot_development

            fig, ax = new_figure(figsize=(6, 4))
            plot_development(history, innate_v_th_mV=config.development.innate_v_th_mV, ax=ax)
            return fig

        figures = {
            "attempt_rate": curves("attempt_rate"),
            "failures": curves("failures"),
            "development": development_figure,
        }
        table = ctx._tables["attempts"].rows
        step_s = config.fly.integration_time_s

        def nwb():
            return gap_nwb_content(table, history, step_s)

        return Result(
            summary,
            figures,
            {"development": dev, "attempt": attempt, "success": success, "nwb": nwb},
        )

    def headline(self, result: Result) -> str:
        """The 50% boundary of each condition."""
        c = result.summary["conditions"]
        return "gap climbing: 50% decision boundary (mm): " + ", ".join(
            f"{name} {_mm(c[name]['boundary_mm'])}" for name in c
        )

    def report(self, results: dict[str, Result], out) -> list[str]:
        """The gap section of ``reproduce``'s report, its sentences derived from the numbers."""
        s = results[self.name].summary
        c = s["conditions"]
        lines = [
            "## Drosophila gap climbing (Section II; Pick & Strauss 2005, Krause et al. 2019)",
            "",
            "| condition | 50% decision boundary (mm) | crossing limit (mm) | mean V_th (mV) | attempt rate at the widest gap |",
            "| --- | --- | --- | --- | --- |",
        ]
        for name, cond in c.items():
            lines.append(
                f"| {name} | {_mm(cond['boundary_mm'])} | {cond['limit_mm']:.2f} | "
                f"{cond['v_th_mV_mean']:.2f} | {cond['attempt_rate'][-1]:.2f} |"
            )
        se = s["size_effects"]
        ratio = se["light"]["boundary_ratio"]
        ds, dl = c["dark_small"], c["dark_large"]
        shown = [name for name, ok in s["findings"].items() if ok]
        lines += [
            "",
            f"Light-reared large flies' boundary is {_ratio(ratio)} times the small flies' (bodies "
            f"{se['light']['body_ratio']:.2f} times); their attempt curves lie "
            f"{se['light']['attempt_shift_mm']:.2f} mm apart, the dark-reared flies' "
            f"{se['dark']['attempt_shift_mm']:.2f} mm. Dark-reared flies attempt "
            f"{100 * ds['attempt_rate_beyond_limit']:.0f}% (small) and "
            f"{100 * dl['attempt_rate_beyond_limit']:.0f}% (large) of the gaps they cannot cross; the "
            f"dCREB2 flies' boundary is {_mm(c['pb_blocked']['boundary_mm'])} mm; with PB output "
            f"blocked at test the attempt rate spans {c['pb_tnt']['attempt_rate_range']:.2f} over "
            f"the gaps. Findings shown: {len(shown)} of {len(s['findings'])} (docs/fly.md).",
            "",
        ]
        for name in ("attempt_rate", "failures", "development"):
            lines += [f"![{name}](gap/{name}.png)", ""]
        return lines


#: The registered experiment.
EXPERIMENT = register(GapExperiment())


#: The trials table's columns of a gap run's NWB file: one row per test approach.
NWB_TRIAL_COLUMNS = {
    "condition": "the rearing condition and body-size group",
    "fly": "the fly (0-based over the whole population)",
    "gap_mm": "the gap's width, mm",
    "baseline_mm": "the parallax baseline E walked before the edge, mm",
    "k": "the PB network's decoded k = D/E (NaN out of range)",
    "attempted": "whether the decision neuron fired (the fly attempts)",
    "success": "1 if the attempt crossed, 0 if not, NaN without an attempt",
    "v_th": "the fly's V_th after development, mV",
}


def gap_nwb_content(rows: list[dict], history: dict, step_s: float):
    """A gap run for :func:`cx_bodysize.io.write_nwb`: the test approaches one after another,
    each the fly's integration time long (a nominal timeline: the flies' approaches are
    independent), and each condition's mean V_th over the development rounds (one round a
    nominal second). The batched decisions record no spikes, so there are no units."""
    from cx_bodysize.io import NWBContent

    trials = []
    for j, r in enumerate(rows):
        success = math.nan if r["success"] is None else float(bool(r["success"]))
        trials.append(
            {
                "start_time": j * step_s,
                "stop_time": (j + 1) * step_s,
                "condition": str(r["condition"]),
                "fly": int(r["fly"]),
                "gap_mm": float(r["gap_mm"]),
                "baseline_mm": float(r["baseline_mm"]),
                "k": float(r["k"]),
                "attempted": bool(r["attempted"]),
                "success": success,
                "v_th": float(r["v_th"]),
            }
        )
    series = {
        name: {
            "data": np.asarray(h).mean(axis=1),
            "timestamps": np.arange(np.asarray(h).shape[0], dtype=float),
            "unit": "mV",
            "description": f"mean V_th of the {name} flies over development rounds "
            "(one round a nominal second)",
        }
        for name, h in history.items()
    }
    subject = {
        "subject_id": "simulated-flies",
        "species": "Drosophila melanogaster",
        "sex": "U",
        "description": "a simulated population of flies of cx_bodysize.fly (six conditions of rearing and PB block)",
    }
    notes = (
        f"The timeline is nominal: the flies' test approaches are independent, laid end to "
        f"end, {step_s:g} s each; V_th over development has one round a nominal second."
    )
    return NWBContent(trials, NWB_TRIAL_COLUMNS, [], series, subject, notes)


def _ratio(x) -> str:
    """A ratio for a sentence; NaN (a boundary beyond the tested gaps) says so."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.2f}"


def _by_um(gaps, counts) -> dict[str, int]:
    """Counts per gap, keyed by the gap's width in whole micrometres."""
    return {f"{1000 * g:.0f}": int(n) for g, n in zip(gaps, counts, strict=True)}


def _mm(x) -> str:
    """A boundary for a sentence: NaN (none fitted) and None (its JSON form) say so."""
    return "none" if x is None or not math.isfinite(x) else f"{x:.2f}"


#: ``run_gap(config=None, seed=0, out_dir=None, ...)``: the fly's gap crossing.
run_gap = run_alias(
    EXPERIMENT,
    "run_gap",
    "Develop the six populations of flies and test them on the gaps.",
    seed="""Root of a SeedSequence: one child per condition, one grandchild per fly. A
    fly's generator draws its body length, the gaps and speeds of its approaches, its
    explorations and its crossing outcomes.""",
    writes="""``attempts.csv`` (one row per test approach), ``development.csv`` (one row per
    development decision), ``attempt_rate.png``, ``failures.png``, ``development.png``""",
    returns="""The summary (:class:`GapSummary`): ``conditions.<name>`` for light_small,
    light_large, dark_small, dark_large, pb_blocked (dCREB2) and pb_tnt (PB output
    blocked at test), each with ``gaps_mm``, ``attempt_rate`` (attempts per approach),
    ``success_rate`` (successful crossings per approach), ``failures`` (unsuccessful
    attempts, counted over the population) per gap, and ``boundary_mm`` (50% decision
    boundary, mm); also ``approaches``, ``crossing_probability`` (mean over the flies),
    ``widest_crossable_mm``, ``limit_mm``, ``body_length_mm`` and V_th statistics;
    ``size_effects`` (light, dark) and ``findings``.""",
)


def _write_rows(
    ctx, names, flies, rearings, dev, gaps, baseline, config, k_est, attempt, success
) -> None:
    arena = config.arena

    def test_rows():
        for i, (name, fly, rearing) in enumerate(zip(names, flies, rearings, strict=True)):
            k_eq1 = arena.k(gaps[:, None], baseline[i], fly.eye_height_mm)
            for gi, gap in enumerate(gaps):
                for t in range(config.test_trials):
                    yield {
                        "condition": name,
                        "fly": i,
                        "rearing": rearing.value,
                        "body_length_mm": fly.body_length_mm,
                        "limit_mm": fly.limit_mm,
                        "v_th": dev.v_th[i],
                        "gap_mm": gap,
                        "trial": t,
                        "baseline_mm": baseline[i, gi, t],
                        "k_eq1": k_eq1[gi, t],
                        "k": k_est[i, gi, t],
                        "attempted": attempt[i, gi, t],
                        "success": success[i, gi, t] if attempt[i, gi, t] else None,
                    }

    ctx.table("attempts", ATTEMPT_COLUMNS).extend(test_rows())

    def dev_rows():
        for r in range(dev.gap_mm.shape[0]):
            for i in np.flatnonzero(np.isfinite(dev.gap_mm[r])):
                attempted = dev.fired[r, i] or dev.explore[r, i]
                yield {
                    "condition": names[i],
                    "fly": int(i),
                    "round": r + 1,
                    "gap_mm": dev.gap_mm[r, i],
                    "baseline_mm": dev.baseline_mm[r, i],
                    "k": dev.k[r, i],
                    "fired": dev.fired[r, i],
                    "explore": dev.explore[r, i],
                    "success": dev.success[r, i] if attempted else None,
                    "outcome": dev.outcome[r, i],
                    "v_th": dev.v_th_history[r + 1, i],
                }

    ctx.table("development", DEVELOPMENT_COLUMNS).extend(dev_rows())
