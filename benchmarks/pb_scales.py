"""How the PB network's current scales were chosen: decoding accuracy over a grid.

    python benchmarks/pb_scales.py            # print the table
    python benchmarks/pb_scales.py --write    # and write it into docs/model.md

For each candidate (input_scale, layer1_offset, weight_unit, tau_syn_ms, and dt_ms) it
decodes the accuracy grid of ``cx_bodysize.accuracy`` for three alpha draws (seeds 0, 1, 2)
and gives the fraction within 0.1 of Eq. 1, the fraction with exactly one layer-2 winner, the
largest error and the latest winner spike. ``--write`` replaces the part of docs/model.md
between ``<!-- pb_scales:start -->`` and ``<!-- pb_scales:end -->`` with `block`;
``tests/test_pb_scales.py`` compares that part with a fresh run (the default's rows always,
every row under ``-m slow``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
import marked  # noqa: E402 - benchmarks/marked.py, beside this script

DEFAULT = ParallaxParams()
CANDIDATES = {
    "input_scale": [30.0, 60.0, 100.0, 150.0],
    "layer1_offset": [0.0, 0.25, 0.5, 0.74],
    "weight_unit": [0.7, 1.0, 1.6, 3.0],
    "tau_syn_ms": [5.0, 20.0, 100.0],
    "dt_ms": [0.05, 0.1, 0.2],
}
SEEDS = (0, 1, 2)
GRID = AccuracyConfig(n=240)
PAGE = Path(__file__).resolve().parents[1] / "docs" / "model.md"
#: The block of docs/model.md this script writes.
BLOCK = marked.block(PAGE, "pb_scales")
START, END = BLOCK.start, BLOCK.end


def score(params: ParallaxParams) -> dict:
    net = ParallaxNetwork(params)
    acc, one, worst, late = [], [], 0.0, 0.0
    for seed in SEEDS:
        a, b, k = accuracy_grid(GRID, seed=seed)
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


def rows(only_default: bool = False) -> list[tuple[str, float, dict]]:
    """(parameter, value, `score`) for every candidate, one parameter varied at a time; with
    ``only_default`` the default's rows only (one network, the same score each)."""
    out = []
    for name, values in CANDIDATES.items():
        for v in values:
            if getattr(DEFAULT, name) == v:
                out.append((name, v, "default"))
            elif not only_default:
                out.append((name, v, score(dataclasses.replace(DEFAULT, **{name: v}))))
    default = score(DEFAULT)
    return [(n, v, default if s == "default" else s) for n, v, s in out]


def row_line(name: str, value: float, s: dict) -> str:
    """One row of the page's table (the default's value in bold)."""
    shown = f"**{value:g}**" if getattr(DEFAULT, name) == value else f"{value:g}"
    return (
        f"| {name} | {shown} | {s['accuracy']:.3f} | {s['one_winner']:.3f} | "
        f"{s['max_err']:.3f} | {s['latest_winner_ms']:.1f} |"
    )


def block(table: list[tuple[str, float, dict]]) -> list[str]:
    """The generated part of docs/model.md: what was run, the table, and what it says of the
    window and dt."""
    default = next(s for n, v, s in table if getattr(DEFAULT, n) == v)
    dts = [(v, s) for n, v, s in table if n == "dt_ms"]
    accs = sorted({f"{s['accuracy']:.3f}" for _, s in dts})
    dt_lo, dt_hi = min(v for v, _ in dts), max(v for v, _ in dts)
    return [
        START,
        f"Measured by `python benchmarks/pb_scales.py` ({GRID.n} cases, k from {GRID.k_lo:g} "
        f"to {GRID.k_hi:g}, alpha {GRID.alpha_lo_deg:g} to {GRID.alpha_hi_deg:g} deg, worst of "
        f"{len(SEEDS)} alpha draws; one parameter varied at a time; written here by "
        "`python benchmarks/pb_scales.py --write`):",
        "",
        "| varied | value | within 0.1 of Eq. 1 | exactly one winner | max abs error | latest winner (ms) |",
        "| --- | --- | --- | --- | --- | --- |",
        *(row_line(n, v, s) for n, v, s in table),
        "",
        f"The decision window is {DEFAULT.window_ms:g} ms (the latest winner fires by "
        f"{default['latest_winner_ms']:.1f} ms); dt = {DEFAULT.dt_ms:g} ms. The fraction "
        f"within 0.1 is {' to '.join(accs)} at every dt from {dt_lo:g} to {dt_hi:g} ms.",
        END,
    ]


#: The generated part of a page's text, as lines; and the page rewritten with new lines.
page_block, write = BLOCK.of, BLOCK.write


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="write the table into docs/model.md")
    args = ap.parse_args(argv)
    lines = block(rows())
    print("\n".join(lines))
    if args.write:
        write(lines)
        print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
