"""The angle that one step of the fly's PB network resolves, over the tested gaps.

    python benchmarks/fly_resolution.py

For the default small and large flies (``GapConfig().small_body_mm`` and
``large_body_mm``), at each tested gap, the change of beta - alpha (alpha held) that moves
the network's k = sin(alpha) / sin(beta - alpha) (Eq. 1) by one gain step (the PB's
``gain_step``, one layer-2 neuron): ``gain_step * sin(beta - alpha)^2 / (sin(alpha) cos(beta
- alpha))``, in degrees. docs/fly.md ("Where the model departs from the fly") quotes the
range; ``tests/test_fly.py`` checks the page against :func:`resolution_range`.
"""

from __future__ import annotations

import math
import sys

import numpy as np


def resolution_deg(config=None) -> dict[float, np.ndarray]:
    """Body length (mm) -> the resolved angle (deg) at each of ``config.gaps_mm``."""
    from cx_bodysize.fly.experiment import GapConfig
    from cx_bodysize.model import DEFAULT_PB_PARAMS  # the fly brain's (FlyBrain)

    config = GapConfig() if config is None else config
    gaps = np.asarray(config.gaps_mm, dtype=float)
    out = {}
    for body in (config.small_body_mm, config.large_body_mm):
        fly = config.fly.with_body_length(body)
        alpha, beta = config.arena.angles(
            gaps, np.full(gaps.shape, fly.baseline_mm), np.full(gaps.shape, fly.eye_height_mm)
        )
        d = beta - alpha
        dk_dd = np.sin(alpha) * np.cos(d) / np.sin(d) ** 2
        out[float(body)] = np.degrees(DEFAULT_PB_PARAMS.gain_step / dk_dd)
    return out


def resolution_range(config=None) -> tuple[float, float]:
    """The smallest and largest resolved angle (deg) over both flies and every gap."""
    values = np.concatenate(list(resolution_deg(config).values()))
    return float(values.min()), float(values.max())


def main() -> int:
    for body, deg in resolution_deg().items():
        print(f"{body:g} mm fly: " + ", ".join(f"{d:.3f}" for d in deg) + " deg")
    lo, hi = resolution_range()
    print(f"range: {lo:.2f} to {hi:.1f} degrees")
    return 0 if math.isfinite(lo) and math.isfinite(hi) else 1


if __name__ == "__main__":
    sys.exit(main())
