"""Throughput of the projection methods (frames per second) on this machine, and Ray's failure rate.

Prints, for octahedral and odeco: fast (batched numpy), Ray et al. 2016 (batched) and the per-frame
cvxpy SDP throughput measured in the same run, and the ratio fast / SDP. Targets: fast
octahedral >= 100 000 frames/s, fast odeco >= 20 000 frames/s, each >= 300x the SDP throughput.
With --ray-count it also reports how often Ray's projection is farther than the exact one by more
than 1e-6 (the exact one is the fast projection, which matches the certified SDP to 1e-9, see
scripts/check_projection_exactness.py).

    .venv/bin/python scripts/bench_projection.py
    .venv/bin/python scripts/bench_projection.py --count 200000 --sdp-count 100 --ray-count 100000
"""

import os
import time

import numpy as np

import _common
from solver_lib import projection

DIM = {"octahedral": 9, "odeco": 15}


def best_rate(fn, y, repeats):
    """Best-of-``repeats`` frames per second of fn(y) (the machine may be shared)."""
    fn(y[:100])  # warm caches (seeds, compiled problems)
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(y)
        best = max(best, len(y) / (time.perf_counter() - t0))
    return best


def ray_failures(variety, count, seed, threshold=1e-6):
    rng = np.random.default_rng([seed, 7])
    y = rng.standard_normal((count, DIM[variety]))
    gap = (np.linalg.norm(projection.project(variety, y, method="ray") - y, axis=1)
           - np.linalg.norm(projection.project(variety, y) - y, axis=1))
    return int(np.count_nonzero(gap > threshold)), float(gap.max()), float(gap.min())


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--count", type=int, default=100000, help="frames for the fast / Ray timings")
    parser.add_argument("--sdp-count", type=int, default=40, help="SDP solves timed per variety")
    parser.add_argument("--ray-count", type=int, default=0, help="points for Ray's failure rate (0: skip)")
    parser.add_argument("--repeats", type=int, default=3)
    _common.add_seed(parser)
    args = _common.parse_args(parser, argv)
    rng = np.random.default_rng(args.seed)
    print(f"machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} (timings are best of {args.repeats})")
    for variety, d in DIM.items():
        y = rng.standard_normal((args.count, d))
        fast = best_rate(lambda v: projection.project(variety, v), y, args.repeats)
        ray = best_rate(lambda v: projection.project(variety, v, method="ray"), y[: max(args.count // 4, 1000)], 1)
        ys = rng.standard_normal((args.sdp_count, d))
        sdp = best_rate(lambda v: projection.project(variety, v, method="sdp", return_certificate=True), ys, 1)
        print(f"{variety:>10}: fast {fast:10.0f} frames/s | ray {ray:9.0f} frames/s | sdp {sdp:6.1f} frames/s "
              f"({1e3 / sdp:.1f} ms/frame) | fast/sdp = {fast / sdp:8.0f}x")
    if args.ray_count:
        for variety in DIM:
            n_bad, worst, best = ray_failures(variety, args.ray_count, args.seed)
            print(f"ray {variety}: {n_bad} of {args.ray_count} farther than exact by > 1e-6; "
                  f"largest gap {worst:.3e}; smallest {best:.1e}")


if __name__ == "__main__":
    main()
