"""The parallax accuracy experiment: the PB network's decoded k against Eq. 1 over its range.

``cx-bodysize parallax --out DIR`` (experiment ``parallax``): evenly spaced k from 1.05 to
5.4, alpha drawn per case, all decoded in one batched network run. It writes
``trials.csv`` (one row per case), ``accuracy.png`` and ``raster.png``, and
``summary.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cx_bodysize.experiment import Experiment, Result, RunContext, Summary, register, run_alias
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams
from cx_bodysize.validation import Validated, param

__all__ = [
    "AccuracyConfig",
    "ParallaxSummary",
    "TRIAL_COLUMNS",
    "accuracy_grid",
    "run_parallax_sweep",
    "EXPERIMENT",
]

#: Columns of ``trials.csv``: angles (deg), Eq. 1's k, the decoded k (``k``, as in the
#: robot tables; ``k_est`` before 0.2.0, which :func:`cx_bodysize.io.read_table` reads
#: still), the 0-based layer-2 winner (-1: none), how many layer-2 neurons fired and the
#: winner's time (ms).
TRIAL_COLUMNS = ("alpha_deg", "beta_deg", "k_eq1", "k", "winner", "n_winners", "winner_time_ms")


@dataclass(frozen=True)
class AccuracyConfig(Validated):
    """What the accuracy experiment covers.

    Attributes
    ----------
    n : int, in [1, 100000]
        Number of (k, alpha) cases (one estimate each).
    k_lo, k_hi : float
        Range of true k = D/E (inside the network's 1 to 5.45).
    alpha_lo_deg, alpha_hi_deg : float, deg
        Range of alpha; beta follows from k by Eq. 1.
    tolerance : float
        Largest absolute error of the decoded k counted as correct.
    params : ParallaxParams
        The network (default: the paper's, N = 90).
    """

    n: int = param(240, ge=1, le=100_000)
    k_lo: float = param(1.05, gt=0)
    k_hi: float = param(5.4, gt=0)
    alpha_lo_deg: float = param(10.0, gt=0, lt=180)  # deg
    alpha_hi_deg: float = param(80.0, gt=0, lt=180)  # deg
    tolerance: float = param(0.1, gt=0)
    params: ParallaxParams = ParallaxParams()

    def _check(self) -> None:
        if not self.k_lo < self.k_hi:
            raise self.fail(f"needs k_lo < k_hi, got k_lo={self.k_lo!r}, k_hi={self.k_hi!r}")
        if not self.alpha_lo_deg < self.alpha_hi_deg:
            raise self.fail(
                "needs alpha_lo_deg < alpha_hi_deg, got "
                f"alpha_lo_deg={self.alpha_lo_deg!r}, alpha_hi_deg={self.alpha_hi_deg!r}"
            )
        lo, hi = self.alpha_lo_deg, self.alpha_hi_deg
        top = 1.0 if lo <= 90 <= hi else max(np.sin(np.radians(lo)), np.sin(np.radians(hi)))
        if top >= self.k_lo:
            raise self.fail(
                f"has cases with no triangle (sin(alpha) >= k_lo={self.k_lo!r}): raise k_lo "
                "or narrow the alphas"
            )


def accuracy_grid(config: AccuracyConfig = AccuracyConfig(), seed: int = 0):
    """Angle pairs realising evenly spaced k, with alpha drawn per case.

    Returns
    -------
    alphas, betas : ndarray, rad, shape (n,)
        With ``sin(beta - alpha) = sin(alpha) / k`` (Eq. 1), beta - alpha acute.
    k : ndarray, shape (n,)
        The true k, evenly spaced from ``k_lo`` to ``k_hi``.
    """
    rng = np.random.default_rng(seed)
    k = np.linspace(config.k_lo, config.k_hi, config.n)
    alphas = np.radians(rng.uniform(config.alpha_lo_deg, config.alpha_hi_deg, config.n))
    ratio = np.sin(alphas) / k
    if np.any(ratio >= 1):
        raise ValueError("some (alpha, k) cases have no triangle: sin(alpha)/k >= 1")
    betas = alphas + np.arcsin(ratio)
    if not np.all(betas < math.pi):  # pragma: no cover - only for alpha near 180 deg
        raise ValueError("some cases give beta >= pi")
    return alphas, betas, k


def nwb_content(rows: list[dict], n: int, window_ms: float, dt_ms: float):
    """The accuracy sweep for :func:`cx_bodysize.io.write_nwb`: one trial per case, laid end
    to end in session time (case i from i * ``window_ms``), and the winning layer-2 spike of
    each case as units (a batched run keeps only that spike; ms in, s in the file)."""
    from cx_bodysize.io import NWBContent

    w = window_ms / 1e3
    trials, spikes = [], {}
    for i, r in enumerate(rows):
        trials.append(
            {
                "start_time": i * w,
                "stop_time": (i + 1) * w,
                **{c: float(r[c]) for c in ("alpha_deg", "beta_deg", "k_eq1", "k")},
                "winner": int(r["winner"]),
                "n_winners": int(r["n_winners"]),
                "winner_time_ms": float(r["winner_time_ms"]),
            }
        )
        if int(r["winner"]) >= 0 and math.isfinite(float(r["winner_time_ms"])):
            spikes.setdefault(int(r["winner"]), []).append(i * w + r["winner_time_ms"] / 1e3)
    columns = {
        "alpha_deg": "angle to the target at t1, deg",
        "beta_deg": "angle to the target at t2, deg",
        "k_eq1": "k = D/E of Eq. 1 for the angles (the truth)",
        "k": "k decoded from the PB's layer-2 winner (NaN without one)",
        "winner": "0-based index of the first layer-2 neuron to fire (-1: none)",
        "n_winners": "layer-2 neurons that fired in the winner's time step",
        "winner_time_ms": "time of the winner's spike within the case's window, ms",
    }
    units = [
        {"layer": "pb_layer2", "index": k, "spike_times": sorted(spikes.get(k, []))}
        for k in range(n)
    ]
    subject = {
        "subject_id": "cx_bodysize-pb",
        "sex": "O",
        "description": "a simulated protocerebral bridge parallax network (cx_bodysize.pb)",
    }
    return NWBContent(
        trials,
        columns,
        units,
        {},
        subject,
        notes="Each case is an independent network run; the cases are laid end to end, one "
        f"{window_ms:g} ms window each. Units hold each case's winning layer-2 spike only.",
        spike_resolution_s=dt_ms / 1e3,
    )


@dataclass(frozen=True, kw_only=True)
class ParallaxSummary(Summary):
    """The summary of a ``parallax`` run (``summary.json``), besides the run's fields.

    Attributes
    ----------
    N : int
        Neurons per PB layer.
    k_range : list of float
        The network's range of k = D/E, [G_1, G_N].
    engine : str
        The engine that ran it.
    n_cases : int
        Angle pairs decoded.
    accuracy : float, in [0, 1]
        Fraction decoded within the config's tolerance of Eq. 1.
    one_winner : float, in [0, 1]
        Fraction with exactly one layer-2 neuron firing.
    in_range : float, in [0, 1]
        Fraction with a winner (k resolved).
    max_abs_error, mean_error : float
        Largest absolute and mean error of the decoded k (NaN if nothing was in range).
    winner_time_ms_max : float, ms
        The latest first spike of a winner.
    network_s : float, s
        Wall time of the batched network run.
    """

    N: int
    k_range: list
    engine: str
    n_cases: int
    accuracy: float
    one_winner: float
    in_range: float
    max_abs_error: float
    mean_error: float
    winner_time_ms_max: float
    network_s: float


class AccuracyExperiment(Experiment):
    """The PB accuracy sweep as an experiment (``cx-bodysize parallax``)."""

    name = "parallax"
    config_type = AccuracyConfig
    title = "the PB parallax network's decoded k against Eq. 1 (Section III, Eq. 1 and 2)"
    order = 10
    docs_report = "cx_bodysize.accuracy_report"
    tables = {"trials": TRIAL_COLUMNS}
    summary_type = ParallaxSummary
    nwb = True
    #: The figures a sweep sums up.
    key_figures = ("accuracy", "one_winner", "max_abs_error")
    #: ``--cases N`` for the config field ``n`` (as ``--n N``).
    flag_aliases = {"n": ("--cases",)}

    def run(self, config: AccuracyConfig, seed: int, ctx: RunContext) -> Result:
        """Decode every case of :func:`accuracy_grid` with one batched network run."""
        import time

        alphas, betas, k = accuracy_grid(config, seed)
        net = ParallaxNetwork(config.params, engine=ctx.engine)
        t0 = time.perf_counter()
        batch = net.run_batch(alphas, betas)
        run_s = time.perf_counter() - t0
        err = batch.k - k
        ok = batch.in_range.any()
        summary = ParallaxSummary(
            N=net.params.n,
            k_range=[net.params.k_min, net.params.k_max],
            engine=net.engine,
            n_cases=int(k.size),
            accuracy=float(np.mean(np.abs(err) <= config.tolerance)),
            one_winner=float(np.mean(batch.n_winners == 1)),
            in_range=float(np.mean(batch.in_range)),
            max_abs_error=float(np.nanmax(np.abs(err))) if ok else math.nan,
            mean_error=float(np.nanmean(err)) if ok else math.nan,
            winner_time_ms_max=float(np.nanmax(batch.winner_time_ms)) if ok else math.nan,
            network_s=run_s,
        )
        table = ctx.table("trials", TRIAL_COLUMNS)
        for row in zip(
            np.degrees(alphas),
            np.degrees(betas),
            k,
            batch.k,
            batch.winner,
            batch.n_winners,
            batch.winner_time_ms,
            strict=True,
        ):
            table.append(dict(zip(TRIAL_COLUMNS, row, strict=True)))
        mid = int(np.argmin(np.abs(k - 3.0)))
        params = net.params

        def accuracy_figure():
            from cx_bodysize.plotting import new_figure, plot_parallax_accuracy

            fig, ax = new_figure(figsize=(4.5, 4))
            plot_parallax_accuracy(k, batch.k, k_range=(params.k_min, params.k_max), ax=ax)
            ax.set_title(f"PB network, N = {params.n}")
            return fig

        def raster_figure():
            from cx_bodysize.plotting import new_figure, plot_parallax_raster

            fig, ax = new_figure(figsize=(6, 4))
            plot_parallax_raster(net.estimate(alphas[mid], betas[mid]), params=params, ax=ax)
            return fig

        rows = table.rows
        return Result(
            summary,
            {"accuracy": accuracy_figure, "raster": raster_figure},
            {
                "batch": batch,
                "k_true": k,
                "nwb": lambda: nwb_content(rows, params.n, params.window_ms, params.dt_ms),
            },
        )

    def headline(self, result: Result) -> str:
        """Accuracy, winners and error in one line."""
        s = result.summary
        return (
            f"parallax: {s['n_cases']} cases, {100 * s['accuracy']:.1f}% within "
            f"{s['config']['tolerance']} of Eq. 1, one winner in {100 * s['one_winner']:.1f}%, "
            f"max |error| {s['max_abs_error']:.3f}"
        )

    def report(self, results: dict[str, Result], out: Path) -> list[str]:
        """The PB section of ``reproduce``'s report."""
        s = results[self.name].summary
        c = s["config"]
        return [
            "## PB parallax network (Section III, Eq. 1 and 2)",
            "",
            "| figure | ours | paper |",
            "| --- | --- | --- |",
            f"| resolvable k | network range {s['k_range'][0]:g}..{s['k_range'][1]:.2f}, tested "
            f"{c['k_lo']}..{c['k_hi']} | 1 to 5.45 in steps of 0.05 |",
            f"| cases within {c['tolerance']} of Eq. 1 | {100 * s['accuracy']:.1f}% | - |",
            f"| exactly one layer-2 winner | {100 * s['one_winner']:.1f}% | winner-takes-all |",
            f"| max abs error | {s['max_abs_error']:.3f} | - |",
            f"| latest winner (ms) | {s['winner_time_ms_max']:.1f} | - |",
            "",
            "![decoded k against Eq. 1](parallax/accuracy.png)",
            "",
            "![raster of both layers](parallax/raster.png)",
            "",
        ]


#: The registered experiment.
EXPERIMENT = register(AccuracyExperiment())


#: ``run_parallax_sweep(config=None, seed=0, out_dir=None, ...)``: the accuracy sweep.
run_parallax_sweep = run_alias(
    EXPERIMENT,
    "run_parallax_sweep",
    "Run the accuracy experiment: the decoded k against Eq. 1 over the network's range.",
    seed="Draws the alphas.",
    writes="``trials.csv``, ``accuracy.png``, ``raster.png``",
    returns="""Summary keys (:class:`ParallaxSummary`): ``accuracy`` (fraction within
    ``tolerance``), ``one_winner`` (fraction with exactly one layer-2 neuron firing),
    ``max_abs_error``, ``mean_error``, ``in_range``, ``winner_time_ms_max``.""",
)
