"""The parallax accuracy sweep: the PB network's decoded k against Eq. 1 over its range.

An experiment in this package's sense: a function of (config, seed) that returns a result
dict and writes ``summary.json`` (last, atomically), a tidy ``trials.csv`` and figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cx_bodysize.io import ensure_out_dir, write_csv, write_json
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

__all__ = ["SweepConfig", "accuracy_grid", "run_parallax_sweep"]


@dataclass(frozen=True)
class SweepConfig:
    """What the sweep covers.

    Attributes
    ----------
    n : int
        Number of (k, alpha) cases.
    k_lo, k_hi : float
        Range of true k = D/E (inside the network's 1 to 5.45).
    alpha_lo_deg, alpha_hi_deg : float, deg
        Range of alpha; beta follows from k by Eq. 1.
    tolerance : float
        Largest absolute error of the decoded k counted as correct.
    """

    n: int = 240
    k_lo: float = 1.05
    k_hi: float = 5.4
    alpha_lo_deg: float = 10.0
    alpha_hi_deg: float = 80.0
    tolerance: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.n, int) or self.n < 1:
            raise ValueError(f"SweepConfig.n must be a positive integer, got n={self.n!r}")
        if not 0 < self.k_lo < self.k_hi:
            raise ValueError(f"SweepConfig needs 0 < k_lo < k_hi, got {self.k_lo!r}, {self.k_hi!r}")
        if not 0 < self.alpha_lo_deg < self.alpha_hi_deg < 180:
            raise ValueError(
                "SweepConfig needs 0 < alpha_lo_deg < alpha_hi_deg < 180, got "
                f"{self.alpha_lo_deg!r}, {self.alpha_hi_deg!r}"
            )
        if not self.tolerance > 0:
            raise ValueError(f"SweepConfig.tolerance must be > 0, got {self.tolerance!r}")


def accuracy_grid(config: SweepConfig = SweepConfig(), seed: int = 0):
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
    ok = betas < math.pi
    if not ok.all():  # pragma: no cover - only for alpha near 180 deg
        raise ValueError("some cases give beta >= pi")
    return alphas, betas, k


def run_parallax_sweep(
    config: SweepConfig = SweepConfig(),
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    params: ParallaxParams | None = None,
    engine: str | None = None,
    figures: bool = True,
) -> dict:
    """Decode every case of :func:`accuracy_grid` with one batched network run.

    Parameters
    ----------
    config : SweepConfig
    seed : int
        Draws the alphas.
    out_dir : path-like, optional
        Where to write ``trials.csv``, ``accuracy.png``, ``raster.png`` and, last,
        ``summary.json``. Nothing is written if None.
    params : ParallaxParams, optional
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    figures : bool
        Whether to draw the PNG figures.

    Returns
    -------
    dict
        The summary: ``accuracy`` (fraction within ``tolerance``), ``one_winner`` (fraction
        with exactly one layer-2 neuron firing), ``max_abs_error``, ``mean_error``, ...
    """
    out = None if out_dir is None else ensure_out_dir(out_dir)
    alphas, betas, k = accuracy_grid(config, seed)
    net = ParallaxNetwork(params, engine=engine)
    t0 = time.perf_counter()
    batch = net.run_batch(alphas, betas)
    wall = time.perf_counter() - t0
    err = batch.k - k
    summary = {
        "experiment": "parallax_sweep",
        "seed": seed,
        "config": asdict(config),
        "N": net.params.n,
        "engine": net.engine,
        "n_cases": int(k.size),
        "accuracy": float(np.mean(np.abs(err) <= config.tolerance)),
        "one_winner": float(np.mean(batch.n_winners == 1)),
        "in_range": float(np.mean(batch.in_range)),
        "max_abs_error": float(np.nanmax(np.abs(err))) if batch.in_range.any() else math.nan,
        "mean_error": float(np.nanmean(err)) if batch.in_range.any() else math.nan,
        "winner_time_ms_max": float(np.nanmax(batch.winner_time_ms)) if batch.in_range.any() else math.nan,
        "wall_s": wall,
    }
    if out is not None:
        rows = (
            {
                "alpha_deg": np.degrees(a), "beta_deg": np.degrees(b), "k_eq1": kk, "k_est": ke,
                "winner": w, "n_winners": nw, "winner_time_ms": tw,
            }
            for a, b, kk, ke, w, nw, tw in zip(
                alphas, betas, k, batch.k, batch.winner, batch.n_winners, batch.winner_time_ms,
                strict=True,
            )
        )
        write_csv(out / "trials.csv", rows, ["alpha_deg", "beta_deg", "k_eq1", "k_est", "winner",
                                            "n_winners", "winner_time_ms"])
        if figures:
            _figures(net, alphas, betas, k, batch.k, out)
        write_json(out / "summary.json", summary, kind="parallax_sweep")
    return summary


def _figures(net: ParallaxNetwork, alphas, betas, k, k_est, out: Path) -> None:
    from cx_bodysize.plotting import (
        new_figure,
        plot_parallax_accuracy,
        plot_parallax_raster,
        save_figure,
    )

    fig, ax = new_figure(figsize=(4.5, 4))
    plot_parallax_accuracy(k, k_est, k_range=(net.params.k_min, net.params.k_max), ax=ax)
    ax.set_title(f"PB network, N = {net.params.n}")
    save_figure(fig, out / "accuracy.png")
    mid = int(np.argmin(np.abs(k - 3.0)))
    est = net.estimate(alphas[mid], betas[mid])
    fig, ax = new_figure(figsize=(6, 4))
    plot_parallax_raster(est, params=net.params, ax=ax)
    save_figure(fig, out / "raster.png")
