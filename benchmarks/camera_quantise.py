"""The learned reach with and without the camera's pixel quantisation (``CatchConfig.quantise``,
``CameraParams.quantise``).

    python benchmarks/camera_quantise.py [--out sweeps/camera_quantise] [--seeds 300-319]

runs, one worker,

    cx-bodysize sweep catch --seeds 300-319 --grid tool_length_m=0,0.12
        --grid quantise=false,true --set centroid_noise_px=0.5 --workers 1 --out OUT/sweep

on seeds no setting was tuned on or looked at before (the tuning seeds are 0-9, the reach
table's 100-119, the bodies' 200-219). The per-run table goes to
``docs/data/camera_quantise.csv``; docs/robot.md's camera section quotes `table` of it
(``tests/test_camera.py`` checks the page against the file).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import marked  # noqa: E402 - benchmarks/marked.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data" / "camera_quantise.csv"
PAGE = ROOT / "docs" / "robot.md"
#: The block of docs/robot.md this script writes.
BLOCK = marked.block(PAGE, "camera_quantise")
START, END = BLOCK.start, BLOCK.end
SEEDS = "300-319"
TOOLS_M = (0.0, 0.12)
NOISE_PX = 0.5
COLUMNS = (
    "seed",
    "tool_length_m",
    "quantise",
    "centroid_noise_px",
    "trials",
    "v_th_final",
    "learned_reach_m",
    "true_reach_m",
    "learned_reach_error",
    "test_accuracy",
)


def measure(out: Path, seeds: str = SEEDS) -> pd.DataFrame:
    """Run the sweep into ``out`` and return its table, one row per run."""
    cmd = [
        sys.executable,
        "-m",
        "cx_bodysize.cli",
        "sweep",
        "catch",
        "--seeds",
        seeds,
        "--grid",
        "tool_length_m=" + ",".join(f"{t:g}" for t in TOOLS_M),
        "--grid",
        "quantise=false,true",
        "--set",
        f"centroid_noise_px={NOISE_PX}",
        "--workers",
        "1",
        "--out",
        str(out / "sweep"),
    ]
    if (out / "sweep").is_dir():
        cmd.append("--resume")
    subprocess.run(cmd, check=True, cwd=ROOT)
    t = pd.read_csv(out / "sweep" / "results.csv")
    t = t[t["status"] == "done"].copy()
    t["quantise"] = t["quantise"].astype(str).str.lower() == "true"
    t["centroid_noise_px"] = NOISE_PX
    return t[list(COLUMNS)].sort_values(["quantise", "tool_length_m", "seed"])


def cells(t: pd.DataFrame) -> list[dict]:
    """Per (tool, quantise): the seeds, the median |learned reach error|, the fraction of
    seeds within 10% of the true reach, how many lie within one point of that edge (9-11%),
    how many distinct learned reaches the seeds give, and the median test accuracy."""
    out = []
    for (tool, quantise), g in t.groupby(["tool_length_m", "quantise"], sort=True):
        err = np.abs(g["learned_reach_error"].astype(float))
        out.append(
            {
                "tool_m": float(tool),
                "quantise": bool(quantise),
                "seeds": len(g),
                "median": float(np.median(err)),
                "within": float(np.mean(err <= 0.10)),
                "at_edge": int(np.sum((err > 0.09) & (err <= 0.11))),
                "reaches": int(g["learned_reach_m"].round(6).nunique()),
                "accuracy": float(np.median(g["test_accuracy"].astype(float))),
            }
        )
    return out


def table(t: pd.DataFrame) -> list[str]:
    """The Markdown table docs/robot.md quotes."""
    lines = [
        "| tool | camera | seeds | median abs(learned reach error) | within 10% | seeds at 9-11% "
        "| distinct learned reaches | median test accuracy |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in cells(t):
        camera = "quantised" if c["quantise"] else "ideal (sub-pixel edges)"
        lines.append(
            f"| {100 * c['tool_m']:.0f} cm | {camera} | {c['seeds']} | "
            f"{100 * c['median']:.1f}% | {100 * c['within']:.0f}% | {c['at_edge']} | "
            f"{c['reaches']} | {c['accuracy']:.3f} |"
        )
    return lines


def block(t: pd.DataFrame) -> list[str]:
    """The generated part of docs/robot.md."""
    return [START, *table(t), END]


#: The generated part of a page's text, as lines; and the page rewritten with new lines.
page_block, write = BLOCK.of, BLOCK.write


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "sweeps" / "camera_quantise")
    ap.add_argument("--seeds", default=SEEDS)
    ap.add_argument("--page-only", action="store_true", help="rewrite the page from the file")
    args = ap.parse_args(argv)
    if args.page_only:
        t = pd.read_csv(DATA)
    else:
        t = measure(args.out, args.seeds)
        t.to_csv(DATA, index=False)
        print(f"wrote {DATA.relative_to(ROOT)}")
    write(block(t))
    print("\n".join(table(t)))
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
