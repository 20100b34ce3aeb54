"""The batch scheduler: many independent cases of one network, run in chunks as the engine plans.

A circuit that evaluates many cases (the PB network's parallax estimates) builds one
network holding a copy of itself per case. :class:`BatchScheduler` splits a batch into
chunks (:meth:`Engine.plan <cx_bodysize.engine.registry.Engine.plan>`: the built sizes on
the compiled engine, equal chunks of at most ``max_chunk`` on the runtime), gives each
chunk its runner, runs the chunks (side by side on an engine that says so), and hands each
chunk's spikes back to the circuit to read. It knows no circuit: the circuit gives the
spec and the (cached) runner of each chunk size, the inputs of a range of cases, and how
many neurons each monitored group has per copy.

On an engine that builds ahead, a new machine's first batches do not wait for builds they
hardly need (:meth:`BatchScheduler.chunk_runners`): a chunk size is built once this process
has asked for :data:`~cx_bodysize.engine.batching.BUILD_AFTER_ESTIMATES` cases of the
network in chunks, and until then (and while it builds in the background) its chunks run
one case at a time on the single-case build (:meth:`BatchScheduler.as_singles`), with the
same spikes.
"""

from __future__ import annotations

import json
import threading
from collections import Counter
from collections.abc import Callable, Mapping

import numpy as np

from cx_bodysize.engine.batching import BUILD_AFTER_ESTIMATES, parallel_map
from cx_bodysize.engine.registry import get_engine

__all__ = ["BatchScheduler", "DEMAND"]

#: Cases asked of each network (by its single-case spec) in chunks, in this process: what
#: decides when a chunk size is worth building (:meth:`BatchScheduler.chunk_runners`).
DEMAND: Counter = Counter()
_DEMAND_LOCK = threading.Lock()


class BatchScheduler:
    """Run a batch of cases of ``builder``'s network in chunks, on ``engine``.

    Parameters
    ----------
    builder : str
        The network's builder (``"package.module:function"``).
    engine : str
        A concrete engine name (:func:`~cx_bodysize.engine.select.resolve_engine`).
    spec : callable
        ``spec(size)``: the builder's spec of a network of ``size`` copies.
    network : callable
        ``network(size)``: the runner of that network (the circuit caches them).
    max_chunk : int
        The largest chunk on an engine that plans equal chunks (the runtime).
    widths : mapping or None
        The monitors whose spikes the circuit reads, and each one's neurons per copy (copy
        ``j``'s numbered after those of copies ``0 .. j-1``): what lets a chunk run as
        single cases. None if a case cannot run alone (then every chunk size is built
        when first needed).
    """

    def __init__(
        self,
        builder: str,
        engine: str,
        spec: Callable[[int], dict],
        network: Callable[[int], object],
        *,
        max_chunk: int,
        widths: Mapping[str, int] | None,
    ) -> None:
        self.builder = builder
        self.engine = get_engine(engine)
        self.spec = spec
        self.network = network
        self.max_chunk = max_chunk
        self.widths = None if widths is None else dict(widths)

    def plan(self, total: int) -> list[int]:
        """Chunk sizes for ``total`` cases: each a size the engine runs in one go."""
        return self.engine.plan(total, self.max_chunk)

    def run(self, total: int, inputs, read, *, edited=None) -> list:
        """Run ``total`` cases; the list of ``read(spikes, size, count)`` of each chunk, in order.

        ``inputs(lo, hi, size)`` gives a runner's inputs for cases ``lo:hi``, padded to
        ``size`` copies; ``read`` turns a chunk's spikes (monitor -> (indices, times in ms))
        into what the circuit keeps of its first ``count`` copies. ``edited``: a
        single-case runner whose Brian2 objects the user changed, on which every case then
        runs alone (the other sizes are built from the parameters and would leave the
        changes out).
        """
        bounds, lo = [], 0
        for size in self.plan(total):
            bounds.append((lo, min(lo + size, total), size))
            lo += size

        def one(bound):
            lo, hi, size = bound
            runner = runners[size]
            if runner is None and size in building:  # built in the background by now?
                runner = self.built_chunks(size)
            if runner is None:  # not built (yet): the cases one by one
                spikes = self.as_singles(single, inputs, lo, hi)
            else:
                spikes = runner.run(inputs(lo, hi, size))
            return read(spikes, size, hi - lo)

        # Before any thread: a runner per chunk size, or None for a size not built yet whose
        # chunks run one case at a time on `single`; `building`: the sizes building in the
        # background, looked for again at each of their chunks.
        runners, single, building = self.chunk_runners([b[2] for b in bounds], edited)
        if self.engine.side_by_side and len(bounds) > 1:
            return parallel_map(one, bounds)
        return [one(bound) for bound in bounds]

    def chunk_runners(self, sizes: list[int], edited=None):
        """The runner of each chunk size of a batch, the single-case runner that runs the
        chunks of the sizes not built yet (None where every size has a runner), and the
        sizes among those that are building in the background.

        On a new machine, a chunk size is built only once this process has asked for
        :data:`~cx_bodysize.engine.batching.BUILD_AFTER_ESTIMATES` cases of this network in
        chunks; until then its chunks run as single cases (the single-case network is built
        instead, if it is not yet), and then while the size builds in the background. A
        small first batch does not wait for builds it hardly needs, and a large one waits
        for none. A case run alone gives the same spikes as in a chunk (every copy of the
        network is simulated on its own; ``tests/test_prefetch.py`` compares them bit for
        bit), so this changes how long a first batch takes, never what it returns. It needs
        an engine that builds ahead and ``widths``; otherwise every size is built when it
        is first needed.
        """
        if edited is not None:
            return {s: None for s in sizes}, edited, set()
        chunked = sorted({s for s in sizes if s > 1})
        singles_ok = self.engine.builds and bool(chunked) and self.widths is not None
        runners: dict[int, object] = {}
        if singles_ok:
            runners = {s: self.built_chunks(s) for s in chunked}
            singles_ok = any(r is None for r in runners.values())
        if not singles_ok:
            return {s: self.network(s) for s in sorted(set(sizes))}, None, set()
        key = json.dumps(self.spec(1), sort_keys=True, default=str)
        with _DEMAND_LOCK:
            DEMAND[key] += sum(s for s in sizes if s > 1)
            demand = DEMAND[key]
        demand_met = demand >= BUILD_AFTER_ESTIMATES
        if demand_met:
            if self.engine.built_runner(self.builder, self.spec(1)) is None:
                # Nothing to run single cases on: build what the batch needs, now.
                return {s: self.network(s) for s in sorted(set(sizes))}, None, set()
            missing = [s for s, r in runners.items() if r is None]
            for s in missing:
                self.engine.prefetch(self.builder, dict(self.spec(s)))
            for s in missing:  # a failed background build is built now, and says why
                if not self.engine.building(self.builder, self.spec(s)):
                    runners[s] = self.built_chunks(s) or self.network(s)
        single = self.network(1)
        runners[1] = single
        waiting = {s for s, r in runners.items() if r is None}
        return runners, (single if waiting else None), (waiting if demand_met else set())

    def built_chunks(self, size: int):
        """The runner of chunks of ``size`` if it is built by now, else None."""
        return self.engine.built_runner(self.builder, self.spec(size))

    def as_singles(self, single, inputs, lo: int, hi: int) -> dict:
        """The spikes of one chunk of cases ``lo:hi``, run one case at a time on ``single``
        (the whole window, as a chunk runs), renumbered as the chunk's copies (copy ``j``'s
        neurons after those of copies ``0 .. j-1``)."""
        parts: dict[str, list] = {key: [] for key in self.widths}
        for j, c in enumerate(range(lo, hi)):
            spikes = single.run(inputs(c, c + 1, 1), stop_early=False)
            for key, width in self.widths.items():
                i, t = spikes[key]
                parts[key].append((np.asarray(i) + j * width, np.asarray(t)))
        return {
            key: (
                np.concatenate([i for i, _ in got]).astype(int),
                np.concatenate([t for _, t in got]).astype(float),
            )
            for key, got in parts.items()
        }
