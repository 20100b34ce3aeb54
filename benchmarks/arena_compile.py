"""What the optimisation level, and the debug information, of the EB and FB's Cython code
cost and save in the arena.

    python benchmarks/arena_compile.py [-O3 -O1 -O0]
    python benchmarks/arena_compile.py --debug-info [REPEATS]

For each level, the arena of ``configs/arena.toml`` (``--no-figures``) twice, each in a new
process: first with a new, empty Cython cache (every EB and FB code object is compiled),
then again with that cache (warm). The level is set for every runtime network's code, as
``RuntimeRunner(quick_compile=True)`` sets its own. Prints one JSON line per run, with the
trials' digest and the number of Cython modules in the cache after the run: at another
level the EB's numbers, and so the trials, may differ
(``-ffast-math``), while the same level gives the same trials.

``--debug-info``: the arena at the engine's own level with a new, empty Cython cache, with
Python's ``-g`` (``engine.runtime.no_debug_info`` made to do nothing) and as shipped
(``-g0``), alternated ``REPEATS`` times (default 2), each in a new process. Each line adds
``text_sha256``, a digest of the modules' ``.text`` sections (``objcopy``; null without
it): the same digest is the same machine code.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_RUN = r"""
import contextlib, hashlib, json, sys, tempfile, time
import brian2 as b2
opt, cache = sys.argv[1], sys.argv[2]
b2.prefs.codegen.runtime.cython.cache_dir = cache
from cx_bodysize.engine import runtime

if opt == "-g":  # Python's CFLAGS as they are, with their debug information
    runtime.no_debug_info = lambda compiler: contextlib.nullcontext()
elif opt != "-g0":
    @contextlib.contextmanager
    def flags(self):
        pref = b2.prefs.codegen.cpp
        before = list(pref.extra_compile_args_gcc)
        pref.extra_compile_args_gcc = [a for a in before if not a.startswith("-O")] + [opt]
        try:
            yield
        finally:
            pref.extra_compile_args_gcc = before

    runtime.RuntimeRunner._compile_flags = flags
from cx_bodysize.cli import main
out = tempfile.mkdtemp()
t0 = time.perf_counter()
assert main(["arena", "--config", sys.argv[3], "--out", out + "/a", "--no-figures"]) == 0
wall = time.perf_counter() - t0
summary = json.load(open(out + "/a/summary.json"))
events = hashlib.sha256(open(out + "/a/events.csv", "rb").read()).hexdigest()[:12]
modules = len(list(__import__("pathlib").Path(cache).glob("*.so")))
print(json.dumps({"opt": opt, "wall_s": round(wall, 1), "trials": summary["trials"],
                  "events_sha256": events, "modules": modules}))
"""


def text_digest(cache: str) -> str | None:
    """A digest of the ``.text`` sections of the modules in ``cache``, by name (None
    without ``objcopy``)."""
    objcopy = shutil.which("objcopy")
    if objcopy is None:
        return None
    digest = hashlib.sha256()
    with tempfile.TemporaryDirectory() as tmp:
        text = Path(tmp) / "text"
        for so in sorted(Path(cache).glob("*.so")):
            subprocess.run(
                [objcopy, "-O", "binary", "--only-section=.text", str(so), str(text)], check=True
            )
            digest.update(so.name.encode() + text.read_bytes())
    return digest.hexdigest()[:12]


def _arena(opt: str, cache: str, config: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _RUN, opt, cache, str(config)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    config = Path(__file__).resolve().parents[1] / "configs" / "arena.toml"
    if argv[:1] == ["--debug-info"]:
        repeats = int(argv[1]) if len(argv) > 1 else 2
        for _ in range(repeats):
            for opt in ("-g", "-g0"):
                with tempfile.TemporaryDirectory() as cache:
                    line = _arena(opt, cache, config)
                    line["text_sha256"] = text_digest(cache)
                    print(json.dumps({"run": "new cache", **line}), flush=True)
        return 0
    for opt in argv or ["-O3", "-O1", "-O0"]:
        with tempfile.TemporaryDirectory() as cache:
            for run in ("new cache", "warm"):
                line = _arena(opt, cache, config)
                print(json.dumps({"run": run, **line}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
