"""docs/performance.md's "Time step and window" against a fresh run of benchmarks/window_dt.py.

The table and its sentences are written by ``python benchmarks/window_dt.py --write``.
These tests catch a page that drifts from the decision network: a change to the PB, the
decision neuron or ``DEFAULT_PB_PARAMS`` (its dt and window) that moves a figure the page
quotes, or a figure typed by hand.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "performance.md"


def _bench():
    return load_script("benchmarks/window_dt.py")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_the_default_dt_row_is_a_fresh_run():
    """The default dt's row (bold): the figures that need no reference run (decoded k,
    one winner, latest winner and decision spike) from a fresh run at that dt alone."""
    from cx_bodysize.model import DEFAULT_PB_PARAMS

    bench = _bench()
    dt = DEFAULT_PB_PARAMS.dt_ms
    row = bench.summarise({dt: bench.run(dt)})[0]  # its own reference: agreement is 1
    page = bench.page_block(PAGE.read_text(encoding="utf-8"))
    bold = [line for line in page if line.startswith(f"| **{dt:g}** |")]
    assert len(bold) == 1, "docs/performance.md has no row of the default dt"
    fresh, quoted = _cells(bench.row_line(row)), _cells(bold[0])
    for i in (1, 2, 5, 6):
        assert quoted[i] == fresh[i], (
            f"docs/performance.md's dt {dt:g} row says {quoted[i]}, a fresh run {fresh[i]}: "
            "run `python benchmarks/window_dt.py --write`"
        )
    assert bench.block([row])[1] in page  # what was run
    # docs/model.md's parameter table quotes the same run, rounded
    model = " ".join((ROOT / "docs" / "model.md").read_text(encoding="utf-8").split())
    quoted = (
        f"| window, dt | {DEFAULT_PB_PARAMS.window_ms:g} ms, {dt:g} ms |",
        f"over the accuracy grid at {bench.V_TH.size} thresholds, the latest winner fires at "
        f"{row['latest_winner_ms']:.0f} ms and the latest decision spike at "
        f"{row['latest_decision_ms']:.0f} ms (none after, in a {bench.WINDOW_MS:g} ms window)",
        f"of {len(bench.SEEDS) * bench.GRID_N * bench.V_TH.size:,} cases",
    )
    for q in quoted:
        assert q in model, f"docs/model.md does not say {q!r}"


@pytest.mark.slow
def test_the_whole_section_is_a_fresh_run():
    """The generated part of docs/performance.md equals a fresh run at every dt."""
    bench = _bench()
    rows = bench.summarise({dt: bench.run(dt) for dt in bench.DTS})
    from cx_bodysize.model import DEFAULT_PB_PARAMS

    row = next(r for r in rows if r["dt_ms"] == DEFAULT_PB_PARAMS.dt_ms)
    same = f"gives the same decisions as {bench.DTS[0]:g} ms in {100 * row['fired_agree']:.2f}%"
    assert same in " ".join((ROOT / "docs" / "model.md").read_text(encoding="utf-8").split()), same
    assert bench.page_block(PAGE.read_text(encoding="utf-8")) == bench.block(rows), (
        "docs/performance.md's time-step table differs from `python benchmarks/window_dt.py`: "
        "run it with --write"
    )
