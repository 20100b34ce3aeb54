"""How the decision's time step and window were chosen: accuracy against dt and window.

    python benchmarks/window_dt.py [--json FILE] [--write]

For each Euler step dt it runs the PB network with the decision neuron over the accuracy
grid of ``cx_bodysize.accuracy`` (three alpha draws) at thresholds V_th from 0 to 6 mV, with a
long window (200 ms), and reports:

- ``accuracy``: decoded k within 0.1 of Eq. 1; ``one_winner``: exactly one layer-2 winner;
- ``k_agree`` / ``fired_agree``: same winner / same decision as the reference dt (0.05 ms);
- ``latest_winner_ms``: the latest layer-2 winner;
- ``latest_decision_ms``: the latest first spike of the decision neuron, which bounds the
  window: a decision whose neuron has not fired by then never fires.

``--write`` puts `block` (the table of docs/performance.md's "Time step and window" and its
sentences) between ``<!-- window_dt:start -->`` and ``<!-- window_dt:end -->`` there;
``tests/test_window_dt.py`` compares that part with a fresh run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork

sys.path.insert(0, str(Path(__file__).resolve().parent))
import marked  # noqa: E402 - benchmarks/marked.py, beside this script

DTS = (0.05, 0.1, 0.2, 0.25)
V_TH = np.round(np.arange(0.0, 6.01, 0.25), 2)
WINDOW_MS = 200.0
SEEDS = (0, 1, 2)
GRID_N = 240
PAGE = Path(__file__).resolve().parents[1] / "docs" / "performance.md"
#: The block of docs/performance.md this script writes.
BLOCK = marked.block(PAGE, "window_dt")
START, END = BLOCK.start, BLOCK.end


def run(dt_ms: float, engine: str | None = None) -> dict:
    params = dataclasses.replace(DEFAULT_PB_PARAMS, dt_ms=dt_ms, window_ms=WINDOW_MS)
    net = ParallaxNetwork(params, engine=engine, readout=DecisionNeuron(), max_chunk=4000)
    grids = [accuracy_grid(AccuracyConfig(n=GRID_N), seed=s) for s in SEEDS]
    a = np.concatenate([g[0] for g in grids])
    b = np.concatenate([g[1] for g in grids])
    k = np.concatenate([g[2] for g in grids])
    aa, vv = np.repeat(a, V_TH.size), np.tile(V_TH, a.size)
    bb = np.repeat(b, V_TH.size)
    r = net.run_batch(aa, bb, v_th=vv)
    return {
        "k_true": np.repeat(k, V_TH.size),
        "winner": r.winner,
        "k": r.k,
        "n_winners": r.n_winners,
        "t_win": r.winner_time_ms,
        "fired": r.readout["fired"],
        "first_ms": r.readout["first_spike_ms"],
    }


def summarise(results: dict[float, dict]) -> list[dict]:
    """One row per dt of `run`'s results (keyed by dt): agreement is with ``DTS[0]``, or
    with the first dt given if ``DTS[0]`` is not among them."""
    ref = results.get(DTS[0], next(iter(results.values())))
    rows = []
    for dt, r in results.items():
        err = np.abs(r["k"] - r["k_true"])
        rows.append(
            {
                "dt_ms": dt,
                "accuracy": float(np.mean(err <= 0.1)),
                "one_winner": float(np.mean(r["n_winners"] == 1)),
                "k_agree": float(np.mean(r["winner"] == ref["winner"])),
                "k_within_one": float(np.mean(np.abs(r["winner"] - ref["winner"]) <= 1)),
                "fired_agree": float(np.mean(r["fired"] == ref["fired"])),
                "latest_winner_ms": float(np.nanmax(r["t_win"])),
                "latest_decision_ms": float(np.nanmax(r["first_ms"])),
                "latest_latency_ms": float(np.nanmax(r["first_ms"] - r["t_win"])),
            }
        )
    return rows


def row_line(row: dict) -> str:
    """One row of the page's table (the default dt in bold)."""
    dt = row["dt_ms"]
    shown = f"**{dt:g}**" if dt == DEFAULT_PB_PARAMS.dt_ms else f"{dt:g}"
    return (
        f"| {shown} | {row['accuracy']:.4f} | {row['one_winner']:.4f} | {row['k_agree']:.4f} | "
        f"{row['fired_agree']:.4f} | {row['latest_winner_ms']:.1f} | {row['latest_decision_ms']:.1f} |"
    )


def block(rows: list[dict]) -> list[str]:
    """The generated part of docs/performance.md."""
    from cx_bodysize.pb import ParallaxParams

    d = DEFAULT_PB_PARAMS
    row = next(r for r in rows if r["dt_ms"] == d.dt_ms)
    cases = len(SEEDS) * GRID_N
    k_ok = (
        "every decoded k stays"
        if row["accuracy"] == 1
        else f"{100 * row['accuracy']:.2f}% of the decoded k stay"
    )
    neighbours = (
        "the winners that differ are neighbours"
        if row["k_within_one"] == 1
        else f"{100 * row['k_within_one']:.2f}% of the winners within one neuron"
    )
    latest = row["latest_decision_ms"]
    lat = [r["latest_latency_ms"] for r in rows]
    bare = ParallaxParams()
    return [
        START,
        f"`python benchmarks/window_dt.py` runs the decision network (PB + decision neuron) over "
        f"the accuracy grid ({len(SEEDS)} alpha draws, {cases} cases) at {V_TH.size} thresholds "
        f"from {V_TH[0]:g} to {V_TH[-1]:g} mV, {cases * V_TH.size:,} decisions, in a "
        f'{WINDOW_MS:g} ms window, for each dt. "Agrees" compares with dt = {DTS[0]:g} ms '
        "(written here by `python benchmarks/window_dt.py --write`).",
        "",
        "| dt (ms) | decoded k within 0.1 | one winner | same winner | same decision | "
        "latest winner (ms) | latest decision spike (ms) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *(row_line(r) for r in rows),
        "",
        f"So the decision network (`cx_bodysize.model.DEFAULT_PB_PARAMS`) runs at dt = "
        f"{d.dt_ms:g} ms for {d.window_ms:g} ms: {k_ok} within 0.1 of Eq. 1, "
        f"{100 * row['fired_agree']:.2f}% of decisions are those of dt = {DTS[0]:g} ms "
        f"({neighbours}), and no decision neuron fired after {latest:.1f} ms at that dt in a "
        f"window of {WINDOW_MS:g} ms, so {d.window_ms:g} ms leaves {d.window_ms - latest:.1f} ms "
        f"of margin. The decision neuron fires at most {min(lat):.1f} to {max(lat):.1f} ms after "
        f"the winner (over the dts). The bare PB network (`ParallaxParams()`, used by the "
        f"accuracy sweep) keeps its {bare.window_ms:g} ms window at dt = {bare.dt_ms:g} ms.",
        END,
    ]


#: The generated part of a page's text, as lines; and the page rewritten with new lines.
page_block, write = BLOCK.of, BLOCK.write


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the table as JSON")
    ap.add_argument("--write", action="store_true", help="write the table into the page")
    args = ap.parse_args(argv)
    rows = summarise({dt: run(dt) for dt in DTS})
    lines = block(rows)
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    if args.write:
        write(lines)
        print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
