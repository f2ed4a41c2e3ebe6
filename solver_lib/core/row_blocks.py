"""Row-parallel work on two threads: sparse products by row blocks, and any per-row computation
split at the same rows.

:class:`RowBlocks` multiplies a sparse matrix by (n, c) blocks on two threads (scipy's sparse
products release the GIL), one row block each: the same sums, so the same bits, in less wall time
when a core is free (the diffusion CG's and RTR's dominant product). :meth:`RowBlocks.run_blocks`
runs a caller's per-row work (numpy's array loops and einsum release the GIL too) on the same
blocks: row i's result never depends on where the rows are cut, so it is bit for bit the unsplit
computation. Reductions over all rows (inner products, norms) must stay whole: their sums would
change order. So must BLAS products of a whole (n, k) array (a 2-D ``@``): OpenBLAS computes the
rows left over from its tiles with another kernel, so cutting such a product at an odd row
changes last bits (measured on ``q @ W`` of the tangent map), where einsum and numpy's array loops
give the same bits at every cut (``tests/test_row_blocks.py``).

On a machine whose cores are all busy the second thread only waits for a time slice (measured on
the 118k ball at load 11: 8 % more CPU, 15 % more wall per CG iteration), so it runs only when the
load average leaves a core spare.
"""

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
from scipy.sparse import _sparsetools  # csr_matvecs, the kernel of csr @ (n, c) (scipy pinned in requirements.txt)

__all__ = ["RowBlocks", "spare_cores", "PRODUCT_WORKERS", "PARALLEL_WORK_MIN"]

#: threads of :class:`RowBlocks` (the machines we target share two cores)
PRODUCT_WORKERS = min(2, os.cpu_count() or 1)
#: products with fewer multiply-adds (nonzeros x columns), and row work with fewer array elements,
#: than this run on the calling thread (a thread hand-off costs tens of microseconds)
PARALLEL_WORK_MIN = 500_000


def spare_cores():
    """Cores the 1-minute load average leaves free (this process's own thread counts in the
    load); ``os.cpu_count()`` where the platform has no load average."""
    count = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return count
    return max(int(count - load + 0.5), 0)


class RowBlocks:
    """A sparse (n, m) matrix whose products with (m,) or (m, c) arrays run on
    :data:`PRODUCT_WORKERS` threads, one contiguous block of rows each.

    Every row's sum is the one scipy forms for the whole matrix, so ``A @ x`` is bit for bit the
    product of the unsplit matrix; only the wall time changes (scipy releases the GIL in its
    sparse products). Small products stay on the calling thread. ``workers`` defaults to
    :data:`PRODUCT_WORKERS` when :func:`spare_cores` finds a core free besides this thread, else 1
    (decided once, here).
    """

    def __init__(self, A, *, workers=None):
        A = sp.csr_matrix(A)
        self.matrix = A
        self.shape = A.shape
        if workers is None:
            workers = PRODUCT_WORKERS if spare_cores() >= 1 else 1
        workers = int(workers)
        self.blocks = []
        if workers > 1 and A.shape[0] >= 2 * workers:
            # split where the nonzeros (the work) halve, not the rows
            cuts = np.searchsorted(A.indptr, np.linspace(0, A.nnz, workers + 1)[1:-1])
            bounds = [0, *sorted(set(int(c) for c in cuts)), A.shape[0]]
            self.blocks = [(a, b, A[a:b]) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]

    def __matmul__(self, x):
        return self.matmul(x)

    def matmul(self, x, *, out=None):
        """``A @ x``; with ``out`` (an (n, c) C-contiguous float64 array, reused across calls) the
        product is written there instead of into a new array (scipy's own kernel, zeroed first:
        the same bits, without allocating and copying an (n, c) array per product)."""
        x = np.asarray(x)
        columns = x.shape[1] if x.ndim == 2 else 1
        direct = (out is not None and x.ndim == 2 and x.dtype == np.float64 and self.matrix.dtype == np.float64
                  and x.flags.c_contiguous and out.flags.c_contiguous and out.dtype == np.float64
                  and out.shape == (self.shape[0], columns) and x.shape[0] == self.shape[1])
        serial = len(self.blocks) < 2 or self.matrix.nnz * columns < PARALLEL_WORK_MIN
        if not direct:
            result = self.matrix @ x if serial else self._parallel(x, None)
            if out is None:
                return result
            out[...] = result
            return out
        if serial:
            _matvecs_into(self.matrix, x, out)
            return out
        return self._parallel(x, out)

    def matmul_rows(self, x, out, start, stop):
        """Rows start..stop of ``A @ x`` into ``out[start:stop]``, for (start, stop) a block's
        bounds or (0, n) (as :meth:`run_blocks` hands them out); x (m, c) and out (n, c)
        C-contiguous float64. Inside a row work, the same bits as :meth:`matmul`."""
        _matvecs_into(self._rows(start, stop), x, out[start:stop])

    def _rows(self, start, stop):
        """The matrix's rows start..stop: a block's own slice, or the whole matrix."""
        if (start, stop) == (0, self.shape[0]):
            return self.matrix
        return next(A_ab for a, b, A_ab in self.blocks if (a, b) == (start, stop))

    def run_blocks(self, work, *, size):
        """Call ``work(start, stop)`` once per row block, the blocks after the first on the pool's
        threads, and return when all are done; one call ``work(0, n)`` on this thread when the
        matrix is not split or ``size`` (the array elements the work touches) is below
        :data:`PARALLEL_WORK_MIN`. ``work`` must write only rows start..stop of its outputs, and
        compute row i from rows i of its inputs (or from arrays it only reads)."""
        if len(self.blocks) < 2 or size < PARALLEL_WORK_MIN:
            work(0, self.shape[0])
            return
        futures = [_pool().submit(work, a, b) for a, b, _ in self.blocks[1:]]
        try:
            work(*self.blocks[0][:2])
        finally:
            for f in futures:
                f.result()

    def _parallel(self, x, out):
        """The row blocks' products on the pool's threads; ``out`` (n, c) C-contiguous float64 or None."""
        into = out is not None
        if out is None:
            out = np.empty((self.shape[0],) + x.shape[1:], dtype=np.result_type(self.matrix.dtype, x.dtype))

        def run(a, b):
            if into:
                self.matmul_rows(x, out, a, b)
            else:
                out[a:b] = self._rows(a, b) @ x

        self.run_blocks(run, size=PARALLEL_WORK_MIN)
        return out


def _matvecs_into(A, x, out):
    """``out[...] = A @ x`` for csr A (float64), x (m, c) and out (n, c) C-contiguous float64:
    scipy's multi-vector kernel (which adds A x to its output) on the zeroed ``out``."""
    out.fill(0.0)
    n, m = A.shape
    _sparsetools.csr_matvecs(n, m, x.shape[1], A.indptr, A.indices, A.data, x.ravel(), out.ravel())


_POOL = None
_POOL_LOCK = threading.Lock()


def _pool():
    """The threads of :class:`RowBlocks`, started on first use and shared."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max(PRODUCT_WORKERS - 1, 1), thread_name_prefix="row-blocks")
        return _POOL
