"""The fly's body: size, approach walk and the biomechanical limit of gap crossing.

A Drosophila of about 2.5 mm crosses gaps of a little more than 4 mm [Pick & Strauss 2005]:
about 1.7 body lengths. Adult size varies by about 15% with food and temperature, and the
limit scales with it. Whether one attempt succeeds is drawn from a probability that falls
smoothly (a logistic) around that limit, so the same fly sometimes makes and sometimes
misses a gap near its limit, as real flies do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

__all__ = ["FlyParams", "crossing_probability"]


def _finite(owner: str, name: str, value, *, positive: bool = True) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{owner}.{name} must be a number, got {name}={value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {name}={value!r}")
    if positive and value <= 0:
        raise ValueError(f"{owner}.{name} must be > 0, got {name}={value!r}")


@dataclass(frozen=True)
class FlyParams:
    """One fly: its body and how it walks up to a gap.

    Attributes
    ----------
    body_length_mm : float, mm
        Body length (wild type about 2.5 mm; small and large flies about 15% apart).
    walking_speed_mm_s : float, mm/s
        Mean approach speed over the last ``integration_time_s`` before the edge. It does
        not scale with body length (see ``docs/fly.md``: this is what keeps the parallax
        baseline E independent of size).
    speed_cv : float, in [0, 0.5]
        Coefficient of variation of that speed from one approach to the next; it makes E,
        and so k = D/E, vary between approaches of the same fly.
    integration_time_s : float, s, in [0.5, 2]
        Time over which the fly integrates parallax motion while walking (robot-fly
        studies of the Arena group: 0.5-2 s). E = speed x time.
    limit_body_lengths : float, body lengths
        Gap width crossed with probability 0.5 (1.7: a 2.5 mm fly crosses just over 4 mm).
    limit_width_body_lengths : float, body lengths
        Scale of the logistic fall of the crossing probability around the limit: it falls
        from 0.9 to 0.1 over 4.4 widths (0.06 body lengths: about 0.66 mm for 2.5 mm).
    """

    body_length_mm: float = 2.5  # mm
    walking_speed_mm_s: float = 2.4  # mm/s
    speed_cv: float = 0.1  # 1
    integration_time_s: float = 0.5  # s
    limit_body_lengths: float = 1.7  # body lengths
    limit_width_body_lengths: float = 0.06  # body lengths

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite("FlyParams", f.name, getattr(self, f.name), positive=f.name != "speed_cv")
        if not 0.0 <= self.speed_cv <= 0.5:
            raise ValueError(f"FlyParams.speed_cv must be in [0, 0.5], got speed_cv={self.speed_cv!r}")
        if not 0.5 <= self.integration_time_s <= 2.0:
            raise ValueError(
                "FlyParams.integration_time_s must be in [0.5, 2] s (flies integrate parallax "
                f"over 0.5-2 s of walking), got integration_time_s={self.integration_time_s!r}"
            )

    @property
    def limit_mm(self) -> float:
        """Widest gap (mm) crossed with probability 0.5: ``limit_body_lengths * body_length_mm``."""
        return self.limit_body_lengths * self.body_length_mm

    @property
    def baseline_mm(self) -> float:
        """Mean parallax baseline E (mm): the distance walked in ``integration_time_s``."""
        return self.walking_speed_mm_s * self.integration_time_s

    def with_body_length(self, body_length_mm: float) -> FlyParams:
        """The same fly with another body length (mm); everything else unchanged."""
        return replace(self, body_length_mm=float(body_length_mm))

    def success_probability(self, gap_mm) -> np.ndarray | float:
        """Probability that one crossing attempt of ``gap_mm`` (mm) succeeds.

        ``1 / (1 + exp((gap - limit) / width))``, with limit and width in mm.
        """
        return crossing_probability(gap_mm, self.limit_mm, self.limit_width_body_lengths * self.body_length_mm)


def crossing_probability(gap_mm, limit_mm, width_mm) -> np.ndarray | float:
    """Logistic crossing probability of gaps ``gap_mm`` (mm) for limits ``limit_mm`` (mm).

    Parameters
    ----------
    gap_mm : float or array_like, mm
        Gap widths.
    limit_mm : float or array_like, mm
        The 50% point (broadcast against ``gap_mm``).
    width_mm : float or array_like, mm, > 0
        Logistic scale.
    """
    g = np.asarray(gap_mm, dtype=float)
    z = (g - np.asarray(limit_mm, dtype=float)) / np.asarray(width_mm, dtype=float)
    p = 0.5 * (1.0 - np.tanh(0.5 * z))  # = 1 / (1 + exp(z)), without overflow
    return float(p) if p.ndim == 0 else p
