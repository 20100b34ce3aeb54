"""Rearing conditions as mechanisms, and the development phase of every fly.

Every fly develops through the same code: it walks up to gaps, its PB and decision neuron
decide, it tries the gap, and Eq. 3 judges the decision by the outcome the fly feels. Eq. 3
pairs the outcome with what the PB measured: a round in which no layer-2 neuron of the PB
won (no estimate of the far edge) changes nothing, because there is no distance the outcome
could be learned for (naive flies "have to learn [their size] from the parallax motion of
the retinal images ... while walking", Krause et al. 2019). The rearing conditions differ
only in what that development, or the test, lacks:

* light-reared: vision (the far edge's parallax reaches the PB) and plasticity (Eq. 3's
  changes are consolidated);
* dark-reared: no vision. The PB gets no visual input, so no layer-2 neuron wins and no
  round teaches anything: the fly stays naive;
* PB blocked, no consolidation (dCREB2 knocked down in PB neurons, Krause et al. 2019):
  vision and decisions as in the light, but Eq. 3's changes are not consolidated;
* PB output blocked at test (tetanus toxin in the PB neurons, our reading: expressed only
  for the test, after a light rearing): development as in the light; in the test the PB's
  output, and with it the decision neuron's drive, is cut.

What each condition's flies then do in the test is measured, not assigned
(``docs/fly.md``). Many flies develop in parallel: in each round one batched network run
gives every sighted fly a decision and one gives every blind fly its own.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from cx_bodysize.fly.arena import GapArena
from cx_bodysize.fly.brain import FlyBrain
from cx_bodysize.fly.fly import FlyParams
from cx_bodysize.plasticity import PlasticityParams, classify, update_threshold
from cx_bodysize.validation import Validated, param

__all__ = ["Rearing", "DevelopmentParams", "DevelopmentResult", "develop", "approach_speeds"]


class Rearing(Enum):
    """How a fly grew up."""

    #: Reared in the light: parallax during development, Eq. 3's changes kept.
    LIGHT = "light"
    #: Reared in the dark: no visual input during development, so the PB never measures
    #: a gap and Eq. 3 has nothing to pair an outcome with.
    DARK = "dark"
    #: Light-reared, PB plasticity blocked (dCREB2 knock-down): Eq. 3's changes not kept.
    PB_BLOCKED = "pb_blocked"
    #: Light-reared, PB output blocked at test (tetanus toxin): no drive to the decision
    #: neuron in the test.
    PB_OUTPUT_BLOCKED = "pb_output_blocked"

    @property
    def vision(self) -> bool:
        """Whether the PB gets the far edge's parallax during development."""
        return self is not Rearing.DARK

    @property
    def consolidation(self) -> float:
        """The fraction of each Eq. 3 change that is kept (1: all, 0: none)."""
        return 0.0 if self is Rearing.PB_BLOCKED else 1.0

    @property
    def pb_output_at_test(self) -> bool:
        """Whether the PB drives the decision neuron in the test."""
        return self is not Rearing.PB_OUTPUT_BLOCKED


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
        Eq. 3: dV_th (0.2 mV), the innate V_th (``v_th_init`` = 0 mV, the paper's start)
        and the probability of an exploratory attempt after a silent decision (1.0: a
        developing fly tries every gap it meets, and the decision neuron's output is
        judged as a prediction of the outcome; with rarer exploration V_th settles below
        the limit, see ``docs/fly.md``). The innate V_th is where light-reared flies start
        and where dark-reared and dCREB2 flies stay; ``docs/fly.md`` gives the range of it
        over which each finding holds.
    """

    trials: int = param(80, ge=0)
    gap_lo_mm: float = param(1.0, gt=0)  # mm
    gap_hi_mm: float = param(6.5, gt=0)  # mm
    plasticity: PlasticityParams = field(
        default_factory=lambda: PlasticityParams(delta_v_th=0.2, v_th_init=0.0, explore_prob=1.0)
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
        Gap met and parallax baseline E (the distance walked in the integration time, also
        in the dark).
    k : ndarray, shape (trials, n_flies)
        The PB estimate of D/E (dimensionless); NaN in the dark (no winner), and then the
        round changes no V_th.
    fired, explore, success : ndarray of bool, shape (trials, n_flies)
        Decision, exploratory attempt, and crossing success (False when not attempted).
    explored : ndarray of bool
        Deprecated (read-only, warns): ``explore``'s name before cx_bodysize 0.2.0, read
        until the next release.
    outcome : ndarray of str, shape (trials, n_flies)
        The :class:`~cx_bodysize.plasticity.Outcome` value, "" where nothing happened.
    """

    v_th: np.ndarray
    v_th_history: np.ndarray
    gap_mm: np.ndarray
    baseline_mm: np.ndarray
    k: np.ndarray
    fired: np.ndarray
    explore: np.ndarray
    success: np.ndarray
    outcome: np.ndarray

    @property
    def explored(self) -> np.ndarray:
        """Deprecated: ``explore`` (its name before cx_bodysize 0.2.0)."""
        warnings.warn(
            "DevelopmentResult.explored is deprecated; use DevelopmentResult.explore",
            FutureWarning,
            stacklevel=2,
        )
        return self.explore


def approach_speeds(fly: FlyParams, z) -> np.ndarray:
    """Approach speeds (mm/s) for standard-normal draws ``z``: mean x (1 + cv z), at least 0.2 mean.

    The mean is the fly's own (step length x step frequency), so it scales with its legs.
    """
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
        Each fly's own generator: draws its gaps, speeds, explorations and the motor noise
        of its attempts' reach, so a fly's development does not depend on the others in the
        batch.
    params : DevelopmentParams
    progress : bool
        Show a progress bar (tqdm) over rounds.

    Returns
    -------
    DevelopmentResult

    Notes
    -----
    Every fly is simulated through the same steps; its rearing sets only whether the PB
    sees the gap (``Rearing.vision``) and how much of each V_th change is kept
    (``Rearing.consolidation``). An outcome is judged by the fly alone (did its reach span
    the gap?): a fired decision that fails raises V_th (incorrect attempt), a silent
    decision followed by a successful exploratory attempt lowers it (incorrect give-up);
    Eq. 3 of the paper. A round without a PB estimate (k NaN: no layer-2 winner) changes
    nothing: Eq. 3 has no measured distance to pair the outcome with.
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
        "explore": np.zeros(shape, bool),
        "success": np.zeros(shape, bool),
        "outcome": np.full(shape, "", dtype=object),
    }
    history = np.empty((rounds + 1, n))
    history[0] = v_th
    sighted = np.array([r.vision for r in rearings], dtype=bool)
    kept = np.array([r.consolidation for r in rearings], dtype=float)
    eyes = np.array([f.eye_height_mm for f in flies])
    it = range(rounds)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="development", unit="round")
    for r in it:
        gap = np.empty(n)
        z = np.empty(n)
        u = np.empty(n)
        reach = np.empty(n)
        for i, g in enumerate(rngs):
            gap[i] = g.uniform(params.gap_lo_mm, params.gap_hi_mm)
            z[i] = g.standard_normal()
            u[i] = g.random()  # exploration
            reach[i] = flies[i].attempt_reach_mm(g.standard_normal())  # motor noise
        baseline = np.array(
            [approach_speeds(flies[i], z[i]) * flies[i].integration_time_s for i in range(n)]
        )
        fired = np.zeros(n, dtype=bool)
        k = np.full(n, np.nan)
        if sighted.any():
            alpha, beta = arena.angles(gap[sighted], baseline[sighted], eyes[sighted])
            fired[sighted], k[sighted] = brain.decide(alpha, beta, v_th[sighted])
        if (~sighted).any():
            fired[~sighted] = brain.decide_dark(v_th[~sighted])
        explored = ~fired & (u < plast.explore_prob)
        attempted = fired | explored
        success = attempted & (reach >= gap)
        measured = np.isfinite(k)
        for i in range(n):
            outcome = classify(
                bool(fired[i]), bool(attempted[i]), bool(success[i]) if attempted[i] else None
            )
            if measured[i]:
                change = update_threshold(v_th[i], outcome, plast) - v_th[i]
                v_th[i] = v_th[i] + kept[i] * change
            res["outcome"][r, i] = outcome.value
        res["gap_mm"][r], res["baseline_mm"][r], res["k"][r] = gap, baseline, k
        res["fired"][r], res["explore"][r], res["success"][r] = fired, explored, success
        history[r + 1] = v_th
    return DevelopmentResult(v_th=v_th.copy(), v_th_history=history, **res)
