"""The fly's parts of the generated documentation pages: the gap-climbing run of
``docs/reproduction.md`` and the generated sections of ``docs/fly.md`` (its parameters, the
measured table of ``docs/data/gap.csv`` and the sensitivity to a naive fly's priors).

The gap experiment's report module (``GapExperiment.docs_report``; :mod:`cx_bodysize.pages`
says what a report module is and why the experiment names it rather than importing it). It
also pools the fly's attempts and failures over the seeds of its table
(:func:`pooled_fly_curves`, :func:`fly_limits_mm`), for the robot's figures that put the
fly beside the robot.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cx_bodysize.fly.experiment import FINDINGS, GapConfig
from cx_bodysize.pages import TUNING_SEEDS, PageInputs, PageSection, k_per_mV
from cx_bodysize.report_format import f2, seeds_of, table

__all__ = ["fly_limits_mm", "pooled_fly_curves"]

#: The conditions of docs/fly.md's measured table, in its order.
FLY_CONDITIONS = (
    "light_small",
    "light_large",
    "dark_small",
    "dark_large",
    "pb_blocked",
    "pb_tnt",
)
#: What each condition is, as the table says.
FLY_LABELS = {
    "light_small": "light-reared, small",
    "light_large": "light-reared, large",
    "dark_small": "dark-reared, small",
    "dark_large": "dark-reared, large",
    "pb_blocked": "PB blocked: no consolidation (dCREB2), small",
    "pb_tnt": "PB blocked: no PB output at test (tetanus toxin), small",
}


def _span(x: pd.Series, fmt: str = "{:.2f}") -> str:
    """The median and range of a column over seeds: "4.05 (3.98 to 4.12)"; "-" if none
    finite."""
    v = x.astype(float)
    v = v[np.isfinite(v)]
    if v.empty:
        return "-"
    lo, mid, hi = (
        fmt.format(q + 0.0).replace("-0.00", "0.00") for q in (v.min(), v.median(), v.max())
    )
    return mid if lo == hi else f"{mid} ({lo} to {hi})"


def _bounds(x: pd.Series, top: float) -> str:
    """Boundaries over seeds: the median and range of those inside the tested gaps, and how
    many seeds had none there (all attempted or all refused: "> 6" or "none")."""
    v = x.astype(float)
    inside = v[np.isfinite(v) & (v <= top)]
    out = len(v) - len(inside)
    text = _span(inside) if len(inside) else ""
    if out:
        text += ("; " if text else "") + f"{out} of {len(v)} seeds none inside the gaps"
    return text


def _peak(t: pd.DataFrame, col: str) -> pd.Series:
    """The failure peaks of a condition, NaN on seeds where it attempted no gap at all (an
    attempt rate of 0 beyond the limit and a range of 0 over the gaps: no failures)."""
    none = t[col + "attempt_rate_beyond_limit"].astype(float).eq(0) & t[
        col + "attempt_rate_range"
    ].astype(float).eq(0)
    return t[col + "failure_peak_mm"].astype(float).where(~none)


def parameters(i: PageInputs) -> list[str]:
    """The parameter table of docs/fly.md, from the defaults (the numbers the code uses)."""
    from cx_bodysize.model import DEFAULT_PB_PARAMS as pb

    c = GapConfig()
    fly, dev = c.fly, c.development
    small, large = (fly.with_body_length(c.body_mm(g)) for g in ("small", "large"))
    # The k and alpha of the tested gaps for both sizes (nominal walk), and one step of
    # Eq. 3 at the small fly's limit in mm of gap (k per mV from docs/data/vth_boundary.csv).
    gaps = np.asarray(c.gaps_mm, dtype=float)
    ks = np.concatenate([c.arena.k(gaps, f.baseline_mm, f.eye_height_mm) for f in (small, large)])
    alphas = np.concatenate(
        [c.arena.angles(gaps, f.baseline_mm, f.eye_height_mm)[0] for f in (small, large)]
    )
    k_lim = float(c.arena.k(small.limit_mm, small.baseline_mm, small.eye_height_mm))
    slope = k_per_mV(i.table("vth_boundary"))
    step_k = slope * dev.plasticity.delta_v_th
    step_mm = float(
        c.arena.gap_for_k(k_lim + step_k, small.baseline_mm, small.eye_height_mm) - small.limit_mm
    )
    inside = "inside" if pb.k_min < ks.min() and ks.max() < pb.k_max else "not all inside"
    rows = [
        [
            "body length, small / large",
            f"{c.small_body_mm:g} / {c.large_body_mm:g} mm (sd {c.body_sd_mm:g})",
            "15% apart around the wild type's 2.5 mm [Krause et al. 2019]",
        ],
        [
            "front / hind leg",
            f"{fly.front_leg_body_lengths:g} / {fly.hind_leg_body_lengths:g} body lengths",
            "our assumption (a 2.5 mm fly: "
            f"{fly.front_leg_mm:.2f} / {fly.hind_leg_mm:.2f} mm), isometric",
        ],
        [
            "trunk (hind to front leg bases), stretch",
            f"{fly.trunk_body_lengths:g} body lengths, +{100 * fly.body_stretch:.0f}%",
            "our assumption",
        ],
        [
            "leg extension",
            f"{fly.leg_extension:g} of a leg's length",
            "our assumption: a stretched leg is not straight",
        ],
        [
            "crossing limit = median reach",
            f"{small.limit_mm:.2f} / {large.limit_mm:.2f} mm (2.5 mm fly: {fly.limit_mm:.2f} mm)",
            "from the legs and trunk above: a 2.5 mm fly crosses more than 4 mm [Pick & "
            "Strauss 2005]",
        ],
        [
            "motor noise of the reach",
            f"cv {fly.reach_cv:g}",
            "our assumption: success falls from 0.9 to 0.1 over "
            f"{2 * 1.2816 * fly.reach_sd_mm:.2f} mm for a 2.5 mm fly",
        ],
        [
            "eye height",
            f"{fly.eye_height_body_lengths:g} body lengths ({small.eye_height_mm:.2f} / "
            f"{large.eye_height_mm:.2f} mm)",
            "our assumption",
        ],
        [
            "step length, step frequency",
            f"{fly.step_leg_lengths:g} mean leg lengths ({small.step_length_mm:.2f} / "
            f"{large.step_length_mm:.2f} mm), {fly.step_frequency_hz:g} Hz",
            "step length grows with stepping [Strauss & Heisenberg 1990]; proportional to "
            "leg length and a frequency independent of size: our assumption",
        ],
        [
            "approach speed, its cv",
            f"{small.walking_speed_mm_s:.2f} / {large.walking_speed_mm_s:.2f} mm/s, "
            f"cv {fly.speed_cv:g}",
            "step length x step frequency",
        ],
        [
            "integration time T, baseline E",
            f"{fly.integration_time_s:g} s, E = {small.baseline_mm:.2f} / "
            f"{large.baseline_mm:.2f} mm",
            "flies integrate parallax over 0.5-2 s; the tested gaps then lie at k = "
            f"{ks.min():.2f}-{ks.max():.2f} for both sizes, {inside} the network's range "
            f"({pb.k_min:g}-{pb.k_max:g})",
        ],
        [
            "far-edge offset y0",
            f"{c.arena.edge_offset_mm:g} mm",
            f"half of a {2 * c.arena.edge_offset_mm:g} mm catwalk (our choice); keeps alpha at "
            f"{math.degrees(alphas.min()):.1f} deg or more over the tested gaps",
        ],
        [
            "innate V_th",
            f"{dev.innate_v_th_mV:g} mV",
            "the paper's start; the sensitivity sweep below gives the range",
        ],
        [
            "dV_th",
            f"{dev.plasticity.delta_v_th:g} mV",
            f"one step moves a small fly's boundary by {step_k:.2f} in k, {step_mm:.2f} mm "
            f"({100 * step_mm / small.limit_mm:.0f}% of its limit; {slope:.2f} in k per mV, "
            "`docs/data/vth_boundary.csv`)",
        ],
        [
            "exploration in development",
            f"{dev.plasticity.explore_prob:g}",
            "with less, V_th settles below the limit (below)",
        ],
        [
            "development",
            f"{dev.trials} rounds, gaps {dev.gap_lo_mm:g}-{dev.gap_hi_mm:g} mm",
            "long enough for V_th to settle (`development.png`)",
        ],
    ]
    return [
        "## Parameters and why",
        "",
        "From the defaults of `GapConfig()` (small / large where they differ):",
        "",
        *table(["parameter", "value", "source or reason"], rows),
        "",
    ]


def _findings_cell(t: pd.DataFrame, key: str) -> str:
    col = f"findings.{key}"
    if col not in t:
        return "-"
    v = t[col].astype(str).str.lower().eq("true")
    return f"{int(v.sum())}/{len(v)}"


def _sensitivity(
    t: pd.DataFrame, name: str, column: str, label: str, unit: str, default: float
) -> list[str]:
    """A sensitivity table of docs/fly.md: per grid value of ``t`` (docs/data/NAME.csv), on
    how many seeds each finding shows, with the measured figures behind the naive findings."""
    rows, holds = [], {key: [] for key in FINDINGS}
    for value, g in t.groupby(column, sort=True):
        for key in FINDINGS:
            if _findings_cell(g, key) == f"{len(g)}/{len(g)}":
                holds[key].append(value)
        rows.append(
            [
                f"{value:g}",
                *(_findings_cell(g, key) for key in FINDINGS),
                _span(g["size_effects.light.attempt_shift_mm"]),
                _span(g["size_effects.dark.attempt_shift_mm"]),
                _span(g["conditions.dark_small.attempt_rate_beyond_limit"]),
                _span(g["conditions.pb_blocked.attempt_rate_beyond_limit"]),
            ]
        )
    return [
        f"`cx-bodysize sweep --file sweeps/{name}.toml --out sweeps/{name} --workers 1` "
        f"(seeds {seeds_of(t)}; `docs/data/{name}.csv`): for each {label}, on how many seeds "
        "each finding shows, and the light- and dark-reared size effects (mm) and the "
        "attempt rates beyond the limit of dark-reared small and dCREB2 flies (median and "
        "range over the seeds).",
        "",
        *table(
            [
                f"{label} ({unit})",
                *FINDINGS,
                "light shift (mm)",
                "dark shift (mm)",
                "dark_small beyond limit",
                "dCREB2 beyond limit",
            ],
            rows,
        ),
        "",
        _holds_sentence(holds, sorted(set(t[column])), default, label, unit),
        "",
    ]


def _holds_sentence(holds: dict, values: list, default: float, label: str, unit: str) -> str:
    """Over which grid values each finding shows on every seed (the run of values around the
    default, or all such values if the default is not among them), and whether the default
    lies in every such range."""
    parts, inside = [], True
    for key, ok in holds.items():
        if default in ok:
            i = values.index(default)
            lo = hi = i
            while lo > 0 and values[lo - 1] in ok:
                lo -= 1
            while hi < len(values) - 1 and values[hi + 1] in ok:
                hi += 1
            span = f"{values[lo]:g} to {values[hi]:g}"
        else:
            inside = False
            span = ", ".join(f"{v:g}" for v in ok) or "none of the values"
        parts.append(f"{key} {span}")
    verdict = "lies inside every range" if inside else "lies outside at least one range"
    return (
        f"Each finding shows on every seed for the {label} ({unit}) values: "
        + "; ".join(parts)
        + f". The default, {default:g} {unit}, {verdict}."
    )


def measured(i: PageInputs) -> list[str]:
    """docs/fly.md's "Measured": the 20-seed table of ``docs/data/gap.csv``."""
    g, t = i.summary("gap"), i.table("gap")
    seeds = seeds_of(t)
    top = g["config"]["gaps_mm"][-1]
    rows = []
    for name in FLY_CONDITIONS:
        col = f"conditions.{name}."
        rows.append(
            [
                f"{name}: {FLY_LABELS[name]}",
                _bounds(t[col + "boundary_mm"], top),
                f"{t[col + 'limit_mm'].astype(float).iloc[0]:.2f}",
                _span(t[col + "v_th_mV_mean"]),
                _span(t[col + "attempt_rate_beyond_limit"]),
                _span(t[col + "attempt_rate_range"]),
                _span(_peak(t, col), "{:.1f}"),
            ]
        )
    light_ratio = t["size_effects.light.boundary_ratio"]
    body = float(t["size_effects.light.body_ratio"].iloc[0])
    limit_ratio = float(t["size_effects.light.limit_ratio"].iloc[0])
    findings_rows = [[key, text, _findings_cell(t, key)] for key, text in FINDINGS.items()]
    return [
        "## Measured",
        "",
        f"`cx-bodysize sweep --file sweeps/gap.toml --out sweeps/gap --workers 1` (seeds {seeds}, "
        f"none of them a tuning seed ({TUNING_SEEDS}); `docs/data/gap.csv`). Per condition, "
        "the median and range over the seeds of: the 50% decision boundary (mm; seeds where "
        "the fit lies outside the tested gaps are counted apart), the nominal fly's crossing "
        "limit (mm), the mean V_th after development (mV), the attempt rate at the gaps wider "
        "than the limit, the range of the attempt rate over the tested gaps (0: the gap does "
        "not shape the decision) and the gap of most failures (mm).",
        "",
        *table(
            [
                "condition",
                "boundary (mm)",
                "crossing limit (mm)",
                "mean V_th (mV)",
                "attempt rate beyond the limit",
                "attempt rate range over gaps",
                "most failures at (mm)",
            ],
            rows,
        ),
        "",
        "**Size effects.** Light-reared large over small boundary: "
        f"{_span(light_ratio)}, against bodies {body:.2f} and crossing limits "
        f"{limit_ratio:.2f} times apart; the literature has the decision scale with body "
        "size (our reading: in proportion), flies of about 15% different size [Krause et al. "
        "2019]. The shift between the large and the small flies' attempt curves (the area "
        "between them, mm; `experiment.size_effect`): light-reared "
        f"{_span(t['size_effects.light.attempt_shift_mm'])} mm, dark-reared "
        f"{_span(t['size_effects.dark.attempt_shift_mm'])} mm.",
        "",
        "**The findings** (`cx_bodysize.fly.FINDINGS`, checked on each run by "
        "`cx_bodysize.fly.findings`), on how many seeds each shows:",
        "",
        *table(["finding", "as measured", "seeds"], findings_rows),
        "",
    ]


def sensitivity(i: PageInputs) -> list[str]:
    """docs/fly.md's sensitivity to the priors of a naive fly: the sweeps of the innate V_th
    (``docs/data/gap_sensitivity.csv``) and of the integration time (``gap_integration.csv``)."""
    return [
        "## Sensitivity to the priors of a naive fly",
        "",
        *_sensitivity(
            i.table("gap_sensitivity"),
            "gap_sensitivity",
            "development.plasticity.v_th_init",
            "innate V_th",
            "mV",
            GapConfig().development.innate_v_th_mV,
        ),
        *_sensitivity(
            i.table("gap_integration"),
            "gap_integration",
            "fly.integration_time_s",
            "integration time",
            "s",
            GapConfig().fly.integration_time_s,
        ),
    ]


def reproduction(i: PageInputs) -> list[str]:
    """docs/reproduction.md's gap climbing: seed 0 (``results/gap/``)."""
    g = i.summary("gap")
    c = g["conditions"]
    names = list(c)

    def bound(x):
        # None: the summary's JSON null, a boundary the fit could not place (never attempts).
        return (
            "beyond the tested gaps"
            if x is None or not math.isfinite(x) or x > g["config"]["gaps_mm"][-1]
            else f"{x:.2f}"
        )

    def peak(x):
        return "none" if x is None or not math.isfinite(x) else f"{x:.1f}"

    rows = [
        [
            name,
            bound(c[name]["boundary_mm"]),
            f"{c[name]['limit_mm']:.2f}",
            f2(c[name]["v_th_mV_mean"]),
            f2(c[name]["attempt_rate_beyond_limit"]),
            peak(c[name]["failure_peak_mm"]),
        ]
        for name in names
    ]
    return [
        "## Drosophila gap climbing (Section II), seed 0",
        "",
        "The paper builds on these findings without a figure of its own; `results/gap/` holds the "
        "run and docs/fly.md how each finding arises, with five more seeds.",
        "",
        *table(
            [
                "condition",
                "50% boundary (mm)",
                "crossing limit (mm)",
                "mean V_th (mV)",
                "attempt rate beyond the limit",
                "most failures at (mm)",
            ],
            rows,
        ),
        "",
    ]


def fly_limits_mm(t: pd.DataFrame) -> dict:
    """Each fly condition's crossing limit (mm) from the fly's table (``docs/data/gap.csv``):
    the body's, the same on every seed."""
    out = {}
    for col in (c for c in t.columns if c.endswith(".limit_mm")):
        v = t[col].astype(float)
        if v.max() - v.min() > 1e-9:
            raise ValueError(f"{col} differs between the seeds")
        out[col.split(".")[1]] = float(v.iloc[0])
    return out


def pooled_fly_curves(t: pd.DataFrame, names=("light_small", "light_large")) -> dict:
    """The fly's attempts and failures per gap width, pooled over the seeds of its table
    (``docs/data/gap.csv``: the counts ``conditions.NAME.attempts_by_um.*`` and
    ``failures_by_um.*`` over ``approaches_per_gap``), for each condition of ``names``."""
    out = {}
    for name in names:
        prefix = f"conditions.{name}."
        um = sorted(
            (
                c[len(prefix) + len("attempts_by_um.") :]
                for c in t.columns
                if c.startswith(prefix + "attempts_by_um.")
            ),
            key=int,
        )
        if not um:
            raise ValueError(f"the fly's table has no {prefix}attempts_by_um.* columns")
        n = float(t[prefix + "approaches_per_gap"].sum())
        out[name] = {
            "gaps_mm": np.array([int(u) / 1000 for u in um]),
            "attempt": np.array([t[f"{prefix}attempts_by_um.{u}"].sum() for u in um]) / n,
            "failure": np.array([t[f"{prefix}failures_by_um.{u}"].sum() for u in um]) / n,
            "runs": len(t),
        }
    return out


#: The fly's sections: its seed-0 run on docs/reproduction.md, and docs/fly.md's parameters,
#: measured table and sensitivity.
SECTIONS = (
    PageSection("reproduction.md", reproduction, order=40),
    PageSection("fly.md", parameters, title="Parameters and why"),
    PageSection("fly.md", measured, title="Measured"),
    PageSection("fly.md", sensitivity, title="Sensitivity to the priors of a naive fly"),
)
#: No figure of its own: the robot's report modules draw the fly beside the robot.
FIGURES = ()
