"""Batching: chunk plans for many copies of one network, and running chunks side by side.

A circuit that evaluates many independent cases (many parallax estimates) builds one network
holding a copy of itself per case, and runs the cases in chunks. On the compiled engine a
chunk must be one of the built sizes (:data:`SIZES`); :func:`plan_chunks` covers a batch
with the least cost, and :func:`parallel_map` runs the chunks two at a time on two cores.
"""

from __future__ import annotations

import concurrent.futures
import functools
import os

import numpy as np

__all__ = [
    "SIZES",
    "RUN_OVERHEAD_ESTIMATES",
    "BUILD_AFTER_ESTIMATES",
    "chunk_cost",
    "plan_chunks",
    "equal_chunks",
    "parallel_map",
]

#: Batch sizes with a compiled build. A batch is run in chunks of these sizes. The largest
#: is cache-sized: 256 estimates of the 90-neuron network (46,000 neurons, their state and
#: synapses about 2 MB) stay in a core's cache through the whole window, and were faster an
#: estimate than chunks of 4096, with the same decisions bit for bit (``python
#: benchmarks/chunks.py``; docs/performance.md, "Batches"); a chunk of 256 is also served.
SIZES = (1, 16, 256)

#: Fixed cost of one run of a binary (start, load, write results), in estimates' worth of
#: simulation, as measured for one-off runs when the planner was written (a served run
#: costs less; the plans were kept).
RUN_OVERHEAD_ESTIMATES = 32


#: On a new machine, the estimates one process asks of a network in chunks before a chunk
#: size is built for it; until then its chunks run one estimate at a time on the
#: single-estimate build. A build takes some 10-15 s of a core; a single estimate costs a
#: few times as much as one in a chunk (``python benchmarks/chunks.py`` measures both), so
#: 10,000 estimates one by one cost less than the build, and every later process on the
#: machine uses the build once it is there. docs/performance.md, "Chunk sizes built when
#: they pay", gives the figures.
BUILD_AFTER_ESTIMATES = 10_000


def chunk_cost(plan: list[int]) -> int:
    """The cost of a plan of chunk sizes, in estimates: simulated plus fixed overheads."""
    return sum(plan) + RUN_OVERHEAD_ESTIMATES * len(plan)


def plan_chunks(total: int, sizes: tuple[int, ...] = SIZES) -> list[int]:
    """Chunk sizes (each in ``sizes``) covering ``total`` estimates at the least cost.

    The cost is :func:`chunk_cost`: every chunk simulates all its estimates (the last one
    is padded) and pays a fixed overhead per run. Largest chunks first.

    >>> plan_chunks(240)
    [256]
    >>> plan_chunks(40)
    [16, 16, 16]
    """
    if isinstance(total, bool) or not isinstance(total, int | np.integer) or total < 1:
        raise ValueError(f"total must be a positive integer, got total={total!r}")
    return list(_plan(int(total), tuple(sorted(int(s) for s in sizes))))


@functools.lru_cache(maxsize=1024)
def _plan(total: int, sizes: tuple[int, ...]) -> tuple[int, ...]:
    """:func:`plan_chunks` for validated arguments (``sizes`` ascending), remembered."""
    largest = sizes[-1]
    # Whole chunks of the largest size, then the cheapest cover of the remainder (which may
    # itself be one more largest chunk).
    full, rest = divmod(int(total), largest)
    best: list[list[int]] = [[]]  # best[r]: cheapest cover of r estimates
    for r in range(1, rest + 1):
        options = [[s] + best[max(r - s, 0)] for s in sizes]
        best.append(min(options, key=chunk_cost))
    return tuple([largest] * full + sorted(best[rest], reverse=True))


def equal_chunks(total: int, max_chunk: int) -> list[int]:
    """``total`` split into the fewest equal chunks of at most ``max_chunk`` (the runtime's plan)."""
    n_chunks = -(-total // max_chunk)
    return [-(-total // n_chunks)] * n_chunks


def parallel_map(fn, items: list, workers: int | None = None) -> list:
    """``[fn(x) for x in items]``, with up to ``workers`` (default: the cores) at a time.

    For functions that wait on a child process, so threads suffice.
    """
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(items) < 2:
        return [fn(x) for x in items]
    with concurrent.futures.ThreadPoolExecutor(max_workers=min(workers, len(items))) as pool:
        return list(pool.map(fn, items))
