"""How the PB network's current scales were chosen: decoding accuracy over a grid.

    python benchmarks/pb_scales.py

For each candidate (input_scale, layer1_offset, weight_unit, tau_syn_ms) it decodes the
accuracy grid of ``cx_bodysize.accuracy`` for three alpha draws (seeds 0, 1, 2) and prints
the fraction within 0.1 of Eq. 1, the fraction with exactly one layer-2 winner, the
largest error and the latest winner spike. The table in docs/model.md comes from here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

DEFAULT = ParallaxParams()
CANDIDATES = {
    "input_scale": [30.0, 60.0, 100.0, 150.0],
    "layer1_offset": [0.0, 0.25, 0.5, 0.74],
    "weight_unit": [0.7, 1.0, 1.6, 3.0],
    "tau_syn_ms": [5.0, 20.0, 100.0],
}


def score(params: ParallaxParams) -> dict:
    net = ParallaxNetwork(params)
    acc, one, worst, late = [], [], 0.0, 0.0
    for seed in (0, 1, 2):
        a, b, k = accuracy_grid(AccuracyConfig(n=240), seed=seed)
        r = net.run_batch(a, b)
        err = np.abs(r.k - k)
        acc.append(np.mean(err <= 0.1))
        one.append(np.mean(r.n_winners == 1))
        worst = max(worst, float(np.nanmax(err)) if np.isfinite(err).any() else np.inf)
        late = max(
            late,
            float(np.nanmax(r.winner_time_ms)) if np.isfinite(r.winner_time_ms).any() else np.nan,
        )
    return {
        "accuracy": min(acc),
        "one_winner": min(one),
        "max_err": worst,
        "latest_winner_ms": late,
    }


def main() -> None:
    print(
        "| varied | value | accuracy (worst seed) | one winner (worst seed) | max abs error | latest winner (ms) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for name, values in CANDIDATES.items():
        for v in values:
            s = score(dataclasses.replace(DEFAULT, **{name: v}))
            mark = " (default)" if getattr(DEFAULT, name) == v else ""
            print(
                f"| {name} | {v}{mark} | {s['accuracy']:.3f} | {s['one_winner']:.3f} | "
                f"{s['max_err']:.3f} | {s['latest_winner_ms']:.1f} |",
                flush=True,
            )
    for dt in (0.05, 0.1, 0.2):
        s = score(dataclasses.replace(DEFAULT, dt_ms=dt))
        print(
            f"| dt_ms | {dt} | {s['accuracy']:.3f} | {s['one_winner']:.3f} | {s['max_err']:.3f} | "
            f"{s['latest_winner_ms']:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
