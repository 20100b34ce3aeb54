"""Compiling ahead: cheap runs in a background process that fill the caches a later run needs.

On a new machine most of the first ``cx-bodysize reproduce`` was compilation: the compiled
PB networks (once per shape and batch size) and Brian2's Cython extensions of the arena's
EB and FB, about 140 s of the arena's 158 s there, all compiled when the arena, the last
experiment, first ran them. An experiment whose runs need such compilation names a cheap
run of the same kind (:meth:`cx_bodysize.experiment.Experiment.warm_up_config`: the arena
with one ball and no Fig. 7). ``reproduce`` starts them in a background process
(:func:`start`) at a lower priority, so they compile on the second core while the earlier
experiments run; the foreground finds the work done, or waits for it on the caches' locks
(Brian2's per-module lock, the build cache's lock), or does it itself. Nothing is read back
from the background: its runs write into a temporary folder that is removed, and a failure
there changes nothing but the time. It dies with its parent, and is ended when
``reproduce`` ends. ``CX_BODYSIZE_WARMUP=0`` turns it off (``CX_BODYSIZE_PREFETCH=0`` too,
with the background builds).

``python -m cx_bodysize.warmup REQUEST`` is the child's entry point.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["start", "stop", "warm_up_enabled", "warm_up_runs"]


def warm_up_runs(runs: list[tuple[Any, Any]]) -> list[dict]:
    """The warm-up requests for ``(experiment, config)`` pairs, in their order: those whose
    experiment names a cheap run."""
    from cx_bodysize.validation import to_dict

    out = []
    for exp, config in runs:
        cheap = exp.warm_up_config(config)
        if cheap is not None:
            out.append({"experiment": exp.name, "config": to_dict(cheap)})
    return out


def warm_up_enabled() -> bool:
    """False when ``$CX_BODYSIZE_WARMUP`` is ``0``, or background builds are off
    (``$CX_BODYSIZE_PREFETCH=0``)."""
    from cx_bodysize.engine.compiled import prefetch_enabled

    return prefetch_enabled() and os.environ.get("CX_BODYSIZE_WARMUP", "1").strip() != "0"


def start(runs: list[tuple[Any, Any]], engine: str | None = None) -> subprocess.Popen | None:
    """Start the warm-up of ``(experiment, config)`` pairs in a background process; None
    if there is nothing to warm up or background work is off."""
    from cx_bodysize.engine.compiled import _background_child  # dies with us, niced

    requests = warm_up_runs(runs)
    if not requests or not warm_up_enabled():
        return None
    fd, path = tempfile.mkstemp(prefix="cx_warmup_", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump({"engine": engine, "runs": requests}, f)
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "cx_bodysize.warmup", path],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=_background_child,
        )
    except OSError:
        Path(path).unlink(missing_ok=True)
        return None


def stop(proc: subprocess.Popen | None) -> None:
    """End a warm-up (whatever it has compiled stays in the caches)."""
    if proc is None:
        return
    with contextlib.suppress(OSError):
        proc.kill()
    proc.wait()


def main(argv: list[str]) -> int:  # pragma: no cover - runs in the child
    from cx_bodysize import experiment
    from cx_bodysize.validation import from_dict

    path = Path(argv[0])
    try:
        request = json.loads(path.read_text())
    finally:
        path.unlink(missing_ok=True)
    for run in request["runs"]:
        exp = experiment.get(run["experiment"])
        config = from_dict(exp.config_type, run["config"])
        with tempfile.TemporaryDirectory(prefix="cx_warmup_") as out:
            with contextlib.suppress(Exception):  # only the time is at stake
                experiment.run_and_write(
                    exp, config, 0, Path(out) / exp.name, engine=request["engine"], figures=False
                )
    return 0


if __name__ == "__main__":  # pragma: no cover - run in a child process
    sys.exit(main(sys.argv[1:]))
