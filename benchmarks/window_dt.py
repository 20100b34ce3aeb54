"""How the decision's time step and window were chosen: accuracy against dt and window.

    python benchmarks/window_dt.py [--json FILE]

For each Euler step dt it runs the PB network with the decision neuron over the accuracy
grid of ``cx_bodysize.accuracy`` (three alpha draws) at thresholds V_th from 0 to 6 mV, with a
long window (200 ms), and reports:

- ``accuracy``: decoded k within 0.1 of Eq. 1; ``one_winner``: exactly one layer-2 winner;
- ``k_agree`` / ``fired_agree``: same winner / same decision as the reference dt (0.05 ms);
- ``latest_winner_ms``: the latest layer-2 winner;
- ``latest_decision_ms``: the latest first spike of the decision neuron, which bounds the
  window: a decision whose neuron has not fired by then never fires.

The table in docs/performance.md ("Time step and window") comes from here.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork

DTS = (0.05, 0.1, 0.2, 0.25)
V_TH = np.round(np.arange(0.0, 6.01, 0.25), 2)
WINDOW_MS = 200.0


def run(dt_ms: float, engine: str | None = None) -> dict:
    params = dataclasses.replace(DEFAULT_PB_PARAMS, dt_ms=dt_ms, window_ms=WINDOW_MS)
    net = ParallaxNetwork(params, engine=engine, readout=DecisionNeuron(), max_chunk=4000)
    grids = [accuracy_grid(AccuracyConfig(n=240), seed=s) for s in (0, 1, 2)]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the table as JSON")
    args = ap.parse_args()
    results = {dt: run(dt) for dt in DTS}
    ref = results[DTS[0]]
    rows = []
    print(
        "| dt (ms) | accuracy | one winner | k agrees with 0.05 ms | decision agrees | "
        "latest winner (ms) | latest decision spike (ms) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for dt, r in results.items():
        err = np.abs(r["k"] - r["k_true"])
        row = {
            "dt_ms": dt,
            "accuracy": float(np.mean(err <= 0.1)),
            "one_winner": float(np.mean(r["n_winners"] == 1)),
            "k_agree": float(np.mean(r["winner"] == ref["winner"])),
            "k_within_one": float(np.mean(np.abs(r["winner"] - ref["winner"]) <= 1)),
            "fired_agree": float(np.mean(r["fired"] == ref["fired"])),
            "latest_winner_ms": float(np.nanmax(r["t_win"])),
            "latest_decision_ms": float(np.nanmax(r["first_ms"])),
        }
        rows.append(row)
        print(
            f"| {dt} | {row['accuracy']:.4f} | {row['one_winner']:.4f} | {row['k_agree']:.4f} | "
            f"{row['fired_agree']:.4f} | {row['latest_winner_ms']:.1f} | {row['latest_decision_ms']:.1f} |"
        )
    # The latency of the decision neuron after the winner, per V_th, at the chosen dt.
    for dt, r in results.items():
        lat = r["first_ms"] - r["t_win"]
        print(
            f"dt {dt}: latest decision spike after its winner {np.nanmax(lat):.1f} ms; "
            f"latest decision spike at the 100 ms window's cases {np.nanmax(np.where(r['first_ms'] <= 100, r['first_ms'], np.nan)):.1f} ms; "
            f"decisions firing after 100 ms: {int(np.sum(r['first_ms'] > 100))}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
