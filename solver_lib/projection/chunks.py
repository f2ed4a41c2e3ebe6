"""Running a batched computation over chunks of frames, on one or more threads.

Chunks bound the memory of the component-major working arrays; large chunks amortize numpy's
per-call overhead. numpy releases the GIL in its array loops, so two threads use two cores.
"""

import os
from concurrent.futures import ThreadPoolExecutor

__all__ = ["DEFAULT_WORKERS", "chunk_size", "for_each_chunk"]

#: threads of the fast projection: at most two (the machines we target share their cores)
DEFAULT_WORKERS = min(2, os.cpu_count() or 1)
_CHUNK_MIN = 4096
_CHUNK_MAX = 25000


def chunk_size(count, workers):
    """Frames per chunk for ``count`` frames: about two chunks per worker, within [4096, 25000]."""
    return int(min(_CHUNK_MAX, max(_CHUNK_MIN, -(-count // (2 * max(workers, 1))))))


def for_each_chunk(run, count, chunk, workers=1):
    """Call ``run(start, stop)`` for consecutive chunks of ``range(count)``; on ``workers`` threads
    when there is more than one chunk. ``run`` writes its results itself (disjoint slices)."""
    starts = range(0, count, chunk)
    if workers > 1 and count > chunk:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda s: run(s, min(s + chunk, count)), starts))
    else:
        for s in starts:
            run(s, min(s + chunk, count))
