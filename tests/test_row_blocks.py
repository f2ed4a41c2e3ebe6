"""Row-parallel products and row work (solver_lib.core.row_blocks): the same bits as the unsplit
computation, on two threads only when a core is spare."""

import numpy as np
import scipy.sparse as sp

from solver_lib.core import row_blocks


def test_row_blocks_multiply_bit_for_bit():
    # the threaded row-block product forms every row's sum as the whole matrix does
    rng = np.random.default_rng(5)
    A = sp.random(3000, 2500, density=0.01, random_state=6, format="csr") + sp.eye(3000, 2500)
    for workers in (1, 2, 3):
        blocks = row_blocks.RowBlocks(A, workers=workers)
        assert blocks.shape == A.shape
        for x in (rng.standard_normal(2500), rng.standard_normal((2500, 9)), rng.standard_normal((2500, 1))):
            np.testing.assert_array_equal(blocks @ x, A @ x)
    # the split follows the nonzeros: a matrix with all its entries in the first rows still splits there
    skewed = sp.csr_matrix((np.ones(2000), (np.repeat(np.arange(10), 200), np.arange(2000))), shape=(3000, 2000))
    blocks = row_blocks.RowBlocks(skewed, workers=2)
    x = rng.standard_normal((2000, 300))
    np.testing.assert_array_equal(blocks @ x, skewed @ x)
    assert blocks.blocks[0][1] <= 10


def test_row_blocks_product_into_a_buffer_is_the_same_product():
    # matmul(out=) runs scipy's kernel into a reused buffer: the same bits as A @ x, serial or split,
    # and the plain product where out does not fit the kernel (other shape, strides or dtype)
    rng = np.random.default_rng(3)
    A = sp.random(2500, 2500, density=0.02, random_state=4, format="csr") + sp.eye(2500)
    x = rng.standard_normal((2500, 9))
    for workers in (1, 2):
        blocks = row_blocks.RowBlocks(A, workers=workers)
        out = np.full((2500, 9), np.nan)
        for _ in range(2):  # the buffer's previous contents do not leak into the product
            assert blocks.matmul(x, out=out) is out
            np.testing.assert_array_equal(out, A @ x)
        strided = np.asfortranarray(x)
        np.testing.assert_array_equal(blocks.matmul(strided, out=out), A @ x)
        narrow = np.empty((2500, 3))
        np.testing.assert_array_equal(blocks.matmul(x[:, :3].copy(), out=narrow), A @ x[:, :3])
        single = np.empty((2500, 9), dtype=np.float32)
        np.testing.assert_allclose(blocks.matmul(x, out=single), A @ x, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(blocks.matmul(x), A @ x)


def test_row_blocks_thread_only_with_a_spare_core(monkeypatch):
    A = sp.eye(4000, format="csr")
    monkeypatch.setattr(row_blocks, "spare_cores", lambda: 0)
    assert row_blocks.RowBlocks(A).blocks == []  # busy machine: the calling thread alone
    monkeypatch.setattr(row_blocks, "spare_cores", lambda: 1)
    assert len(row_blocks.RowBlocks(A).blocks) == row_blocks.PRODUCT_WORKERS or row_blocks.PRODUCT_WORKERS == 1


def test_row_work_on_the_blocks_is_the_unsplit_work():
    # einsums row by row on the two blocks give the whole array's bits; small work stays on this thread
    rng = np.random.default_rng(7)
    n = 60_000
    A = sp.diags([1.0, 4.0, 1.0], [-1, 0, 1], shape=(n, n), format="csr")
    T = rng.standard_normal((3, n, 9))
    v = rng.standard_normal((3, n))
    whole = np.einsum("knd,kn->nd", T, v)
    for workers in (1, 2):
        blocks = row_blocks.RowBlocks(A, workers=workers)
        out = np.full((n, 9), np.nan)
        calls = []

        def work(a, b):
            calls.append((a, b))
            np.einsum("knd,kn->nd", T[:, a:b], v[:, a:b], out=out[a:b])

        blocks.run_blocks(work, size=T.size)
        np.testing.assert_array_equal(out, whole)
        split = [(a, b) for a, b, _ in blocks.blocks]
        assert sorted(calls) == (split if workers == 2 else [(0, n)])
        assert len(calls) == workers
        calls.clear()
        blocks.run_blocks(work, size=row_blocks.PARALLEL_WORK_MIN - 1)
        assert calls == [(0, n)]


def test_row_work_raises_after_every_block_ended():
    A = sp.eye(4000, format="csr")
    blocks = row_blocks.RowBlocks(A, workers=2)
    ended = []

    def work(a, b):
        if a > 0:
            raise ValueError("second block")
        ended.append(a)

    try:
        blocks.run_blocks(work, size=row_blocks.PARALLEL_WORK_MIN)
    except ValueError as error:
        assert "second block" in str(error)
    else:
        raise AssertionError("the second block's error was lost")
    assert ended == [0]


def test_the_split_einsums_give_the_same_bits_at_every_cut():
    # the row work run on blocks (RTR's tangent map and pull-back, the CG's projection) is einsum,
    # whose sums per row do not depend on where the rows are cut, odd or even
    rng = np.random.default_rng(11)
    n, p, d = 3000, 3, 9
    T = rng.standard_normal((p, n, d))
    v = rng.standard_normal((n, p)).T
    w = rng.standard_normal((n, d))
    S = rng.standard_normal((p, p, n))
    works = (lambda a, b: np.einsum("knd,kn->nd", T[:, a:b], v[:, a:b]),
             lambda a, b: np.einsum("knd,nd->nk", T[:, a:b], w[a:b]),
             lambda a, b: np.einsum("kln,ln->nk", S[:, :, a:b], v[:, a:b]),
             lambda a, b: np.einsum("kbd,kb->bd", T[:, a:b], np.einsum("kbd,bd->kb", T[:, a:b], w[a:b])))
    for work in works:
        whole = work(0, n)
        for cut in range(1480, 1520):
            np.testing.assert_array_equal(np.concatenate([work(0, cut), work(cut, n)]), whole)
