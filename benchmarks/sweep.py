"""The sweep's speed-up on two cores and its scheduling overhead, in one run.

    python benchmarks/sweep.py --json F [--runs 20] [--experiment catch]

Runs the same sweep (``--runs`` seeds of one experiment with its default config, no
figures are different: each task writes its own) on a LocalCluster of 1 worker and of 2
workers, each cluster started before the clock starts. Reports the wall times, the
speed-up (1 worker / 2 workers) and the scheduling overhead per task: the 1-worker wall
time less the sum of the tasks' own times, per task, as a fraction of a task's mean time.
Nothing here asserts a target; docs/performance.md has them.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path


def _timed_sweep(spec, workers: int, out: Path) -> dict:
    import dask
    from distributed import Client, LocalCluster

    from cx_bodysize.sweep import run_sweep, warm_worker

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=50,
        )
        client = Client(cluster)
    try:
        client.run(warm_worker)  # warm imports, as a long sweep has them
        t0 = time.perf_counter()
        result = run_sweep(spec, client, out_dir=out, say=lambda s: None)
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    tasks = result.table["task_s"].astype(float)
    return {
        "workers": workers,
        "wall_s": wall,
        "tasks": int(len(tasks)),
        "task_s_sum": float(tasks.sum()),
        "task_s_mean": float(tasks.mean()),
        "failed": int(result.failed),
        "builds": int(result.builds),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="where to write the figures")
    parser.add_argument("--runs", type=int, default=20, help="seeds (tasks) per sweep")
    parser.add_argument("--experiment", default="catch", help="the experiment to sweep")
    args = parser.parse_args(argv)
    from cx_bodysize.sweep import SweepSpec

    spec = SweepSpec(args.experiment, tuple(range(1000, 1000 + args.runs)))
    with tempfile.TemporaryDirectory() as tmp:
        one = _timed_sweep(spec, 1, Path(tmp) / "one")
        two = _timed_sweep(spec, 2, Path(tmp) / "two")
    overhead = (one["wall_s"] - one["task_s_sum"]) / one["tasks"]
    figures = {
        "machine": platform.platform(),
        "experiment": args.experiment,
        "one_worker": one,
        "two_workers": two,
        "speedup_2_workers": one["wall_s"] / two["wall_s"],
        "overhead_per_task_s": overhead,
        "overhead_fraction_of_task": overhead / one["task_s_mean"],
    }
    args.json.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
