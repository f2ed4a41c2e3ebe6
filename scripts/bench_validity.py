"""Cost of the validity judge (hexmesh.quality.judge_validity) against mesh size.

Grid hex meshes of the unit cube (n^3 hexes) judged against a box tet mesh of the same
resolution (6 n^3 tets), with the boundary quads pushed off the surface by a random fraction of h
so the distance queries do real work; prints seconds per size and the log-log slope against the
hex count.

    python scripts/bench_validity.py [--sizes 8 12 16 24 32 40] [--repeats 3]
"""

import sys
import time

import numpy as np

import _common
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, judge_validity
from solver_lib.mesh.tetmesh import box_mesh


def grid(n):
    idx = np.stack(np.meshgrid(*[np.arange(n + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    c = cells[:, None, :] + HEX_CORNER_OFFSETS[None]
    return idx / n, (c[..., 0] * (n + 1) + c[..., 1]) * (n + 1) + c[..., 2]


def main(argv=None):
    p = _common.parser(__file__, __doc__)
    p.add_argument("--sizes", type=int, nargs="+", default=[8, 12, 16, 24, 32, 40])
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    rng = np.random.default_rng(0)
    counts, times = [], []
    print(f"{'n':>4s} {'hexes':>8s} {'tets':>8s} {'seconds':>8s}  verdict")
    for n in args.sizes:
        tets = box_mesh(n)
        v, h = grid(n)
        v = v + rng.uniform(-0.05, 0.05, v.shape) / n  # inside the 0.1 h tolerance, never inverted
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            verdict = judge_validity(v, h, tets, hex_size=1.0 / n)
            best = min(best, time.perf_counter() - t0)
        counts.append(len(h))
        times.append(best)
        print(f"{n:4d} {len(h):8d} {tets.n_tets:8d} {best:8.3f}  {verdict.criterion or 'valid'}", flush=True)
    slope = np.polyfit(np.log(counts), np.log(times), 1)[0]
    print(f"log-log slope of seconds against hexes: {slope:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
