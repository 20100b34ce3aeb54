"""Rearing conditions and the development phase in which light-reared flies learn V_th.

Light-reared flies walk, see parallax and try gaps during development: each attempt's
outcome, seen by the fly, changes the decision neuron's threshold by Eq. 3. Dark-reared
flies see no parallax during development, so nothing drives Eq. 3 and V_th stays at its
innate value, the same for every body size. In "PB blocked" flies (dCREB2 knocked down in
the protocerebral bridge) the experience is there but the threshold change is not kept:
V_th stays innate too.

Many flies learn in parallel: the development runs in rounds; in each, one batched network
run gives every learning fly one decision, then Eq. 3 updates each fly's V_th.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from cx_bodysize.fly.arena import GapArena
from cx_bodysize.fly.brain import FlyBrain
from cx_bodysize.fly.fly import FlyParams, crossing_probability
from cx_bodysize.plasticity import PlasticityParams, classify, update_threshold
from cx_bodysize.validation import Validated, param

__all__ = ["Rearing", "DevelopmentParams", "DevelopmentResult", "develop", "approach_speeds"]


class Rearing(Enum):
    """How a fly grew up."""

    #: Reared in the light: parallax and visual feedback; V_th learned by Eq. 3.
    LIGHT = "light"
    #: Reared in the dark: no parallax during development; V_th stays innate.
    DARK = "dark"
    #: Light-reared, PB plasticity blocked (dCREB2 knock-down): V_th stays innate.
    PB_BLOCKED = "pb_blocked"

    @property
    def learns(self) -> bool:
        """Whether development changes V_th."""
        return self is Rearing.LIGHT


@dataclass(frozen=True)
class DevelopmentParams(Validated):
    """The development phase.

    Attributes
    ----------
    trials : int, >= 0
        Development rounds: one gap approach and decision per fly each.
    gap_lo_mm, gap_hi_mm : float, mm
        Gaps met during development are drawn uniformly from this range.
    plasticity : PlasticityParams
        Eq. 3: dV_th (0.2 mV), the innate V_th (``v_th_init`` = 1.0 mV) and the
        probability of an exploratory attempt after a silent decision (1.0: a developing
        fly tries every gap it meets, and the decision neuron's output is judged as a
        prediction of the outcome; with rarer exploration V_th settles below the limit,
        see ``docs/fly.md``). The innate V_th is where light-reared flies start and where
        dark-reared and PB-blocked flies stay; ``docs/fly.md`` says why it overestimates
        the body size.
    """

    trials: int = param(80, ge=0)
    gap_lo_mm: float = param(1.0, gt=0)  # mm
    gap_hi_mm: float = param(6.5, gt=0)  # mm
    plasticity: PlasticityParams = field(
        default_factory=lambda: PlasticityParams(delta_v_th=0.2, v_th_init=1.0, explore_prob=1.0)
    )

    def _check(self) -> None:
        if not self.gap_lo_mm < self.gap_hi_mm:
            raise self.fail(
                f"needs gap_lo_mm < gap_hi_mm, got gap_lo_mm={self.gap_lo_mm!r}, "
                f"gap_hi_mm={self.gap_hi_mm!r}"
            )

    @property
    def innate_v_th_mV(self) -> float:
        """The innate V_th (mV), before (or without) learning."""
        return float(self.plasticity.v_th_init)


@dataclass(frozen=True)
class DevelopmentResult:
    """What development did, per fly (shape (n_flies,)) and per round (shape (trials, n_flies)).

    Attributes
    ----------
    v_th : ndarray, mV, shape (n_flies,)
        V_th at the end of development.
    v_th_history : ndarray, mV, shape (trials + 1, n_flies)
        V_th before round 1, after round 1, ...
    gap_mm, baseline_mm : ndarray, mm, shape (trials, n_flies)
        Gap met and parallax baseline E; NaN for flies that do not learn.
    k : ndarray, shape (trials, n_flies)
        The PB estimate of D/E (dimensionless); NaN for flies that do not learn (no
        decision simulated).
    fired, explored, success : ndarray of bool, shape (trials, n_flies)
        Decision, exploratory attempt, and crossing success (False when not attempted).
    outcome : ndarray of str, shape (trials, n_flies)
        The :class:`~cx_bodysize.plasticity.Outcome` value, "" where nothing happened.
    """

    v_th: np.ndarray
    v_th_history: np.ndarray
    gap_mm: np.ndarray
    baseline_mm: np.ndarray
    k: np.ndarray
    fired: np.ndarray
    explored: np.ndarray
    success: np.ndarray
    outcome: np.ndarray


def approach_speeds(fly: FlyParams, z) -> np.ndarray:
    """Approach speeds (mm/s) for standard-normal draws ``z``: mean x (1 + cv z), at least 0.2 mean."""
    return fly.walking_speed_mm_s * np.maximum(1.0 + fly.speed_cv * np.asarray(z, dtype=float), 0.2)


def develop(
    brain: FlyBrain,
    arena: GapArena,
    flies: list[FlyParams],
    rearings: list[Rearing],
    rngs: list[np.random.Generator],
    params: DevelopmentParams,
    *,
    progress: bool = False,
) -> DevelopmentResult:
    """Run the development phase for a population, in batched rounds.

    Parameters
    ----------
    brain : FlyBrain
        The circuit (one network run per round for all learning flies).
    arena : GapArena
        Geometry of the gaps met.
    flies : list of FlyParams, length n
        Each fly's body.
    rearings : list of Rearing, length n
    rngs : list of numpy.random.Generator, length n
        Each fly's own generator: draws its gaps, speeds, explorations and crossing
        outcomes, so a fly's development does not depend on the others in the batch.
    params : DevelopmentParams
    progress : bool
        Show a progress bar (tqdm) over rounds.

    Returns
    -------
    DevelopmentResult

    Notes
    -----
    Only light-reared flies are simulated: without parallax (dark) or without plasticity
    (PB blocked) a decision would leave V_th unchanged, so their V_th is the innate value.
    An outcome is judged by the fly alone (did it reach the far side?): a fired decision
    that fails raises V_th (incorrect attempt), a silent decision followed by a successful
    exploratory attempt lowers it (incorrect give-up); Eq. 3 of the paper.
    """
    n = len(flies)
    if not (len(rearings) == len(rngs) == n):
        raise ValueError(
            f"flies, rearings and rngs must have one length, got {n}, {len(rearings)}, {len(rngs)}"
        )
    plast = params.plasticity
    v_th = np.full(n, params.innate_v_th_mV)
    rounds = int(params.trials)
    shape = (rounds, n)
    res = {
        "gap_mm": np.full(shape, np.nan),
        "baseline_mm": np.full(shape, np.nan),
        "k": np.full(shape, np.nan),
        "fired": np.zeros(shape, bool),
        "explored": np.zeros(shape, bool),
        "success": np.zeros(shape, bool),
        "outcome": np.full(shape, "", dtype=object),
    }
    history = np.empty((rounds + 1, n))
    history[0] = v_th
    learners = np.array([r.learns for r in rearings], dtype=bool)
    idx = np.flatnonzero(learners)
    limits = np.array([flies[i].limit_mm for i in idx])
    widths = np.array([flies[i].limit_width_body_lengths * flies[i].body_length_mm for i in idx])
    it = range(rounds)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="development", unit="round")
    for r in it:
        if idx.size == 0:
            history[r + 1] = v_th
            continue
        gap = np.empty(idx.size)
        z = np.empty(idx.size)
        u = np.empty((idx.size, 2))
        for j, i in enumerate(idx):
            g = rngs[i]
            gap[j] = g.uniform(params.gap_lo_mm, params.gap_hi_mm)
            z[j] = g.standard_normal()
            u[j] = g.random(2)  # exploration, crossing outcome
        baseline = np.array(
            [
                approach_speeds(flies[i], z[j]) * flies[i].integration_time_s
                for j, i in enumerate(idx)
            ]
        )
        alpha, beta = arena.angles(gap, baseline)
        fired, k = brain.decide(alpha, beta, v_th[idx])
        explored = ~fired & (u[:, 0] < plast.explore_prob)
        attempted = fired | explored
        success = attempted & (u[:, 1] < crossing_probability(gap, limits, widths))
        for j, i in enumerate(idx):
            outcome = classify(
                bool(fired[j]), bool(attempted[j]), bool(success[j]) if attempted[j] else None
            )
            v_th[i] = update_threshold(v_th[i], outcome, plast)
            res["outcome"][r, i] = outcome.value
        res["gap_mm"][r, idx], res["baseline_mm"][r, idx], res["k"][r, idx] = gap, baseline, k
        res["fired"][r, idx], res["explored"][r, idx], res["success"][r, idx] = (
            fired,
            explored,
            success,
        )
        history[r + 1] = v_th
    return DevelopmentResult(v_th=v_th.copy(), v_th_history=history, **res)
