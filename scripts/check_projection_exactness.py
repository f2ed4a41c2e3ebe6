"""Exactness check of the projections against the SDP reference (paper §4.2, §5.1).

For each family of random targets (octahedral: Gaussian in R^9; odeco: Gaussian in R^15; odeco-positive:
random positive quartics p(x) = sum_j (x^T A_j x)^2, unit norm in odeco coordinates) this solves the SDP
for every point (slow; the seconds per solve are printed; progress on stderr), then reports

* how many SDP solutions are certified exact (eigenvalue ratio lambda_2 / lambda_1 <= threshold),
* how often the fast projection is farther from y than the exact SDP projection by more than --tol,
* the largest such gap.

SDP results are cached in --cache (npz per family/count/seed; default out/cache/sdp) so later runs
(and fig05_sdp_certificates.py) reuse them.

    .venv/bin/python scripts/check_projection_exactness.py --count 10000
    .venv/bin/python scripts/check_projection_exactness.py --count 200 --families octahedral
"""

import os
import sys
import time

import numpy as np

import _common
from solver_lib.varieties import octahedral as oc
from solver_lib import projection
from solver_lib.projection import sdp as projection_sdp
from solver_lib.core import spherical_harmonics as sh

FAMILIES = ("octahedral", "odeco", "odeco-positive")
#: default --cache of this script and fig05_sdp_certificates.py
SDP_CACHE = _common.cache_dir("sdp")
VARIETY = {"octahedral": "octahedral", "odeco": "odeco", "odeco-positive": "odeco"}


def positive_quartics(count, rng, terms=3):
    """(count, 15) odeco coordinates of p(x) = sum_j (x^T A_j x)^2, A_j symmetric Gaussian, |c| = 1.

    SH coefficients by exact quadrature (``quartic_coefficients`` convention), divided by
    ``octahedral.BAND4_SCALE`` (the odeco scaling: ``odeco.frames_from_coeffs`` multiplies by it).
    """
    pts, w = sh.sphere_quadrature(8)
    Y = sh.basis(pts, (0, 2, 4))
    out = np.empty((count, 15))
    for start in range(0, count, 2000):
        n = min(2000, count - start)
        A = rng.standard_normal((n, terms, 3, 3))
        A = A + np.swapaxes(A, -1, -2)
        values = (np.einsum("pi,njik,pk->npj", pts, A, pts) ** 2).sum(axis=2)  # (n, P)
        out[start:start + n] = (values * w) @ Y / oc.BAND4_SCALE
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def targets(family, count, seed):
    rng = np.random.default_rng([seed, FAMILIES.index(family)])
    if family == "octahedral":
        return rng.standard_normal((count, 9))
    if family == "odeco":
        return rng.standard_normal((count, 15))
    return positive_quartics(count, rng)


def sdp_results(family, count, seed, cache):
    """SDP projections of the family's targets: dict y, q, ratio, exact, objective, seconds (cached)."""
    path = os.path.join(cache, f"sdp_{family}_{count}_{seed}.npz") if cache else None
    if path and os.path.exists(path):
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    y = targets(family, count, seed)
    q, cert = projection.project(VARIETY[family], y, method="sdp", return_certificate=True,
                                 progress=projection_sdp.progress_printer(f"SDP {family}", every=5.0))
    out = {"y": y, "q": q, "ratio": cert.ratio, "exact": cert.exact, "objective": cert.objective,
           "seconds": np.array(cert.seconds)}
    if path:
        os.makedirs(cache, exist_ok=True)
        np.savez(path, **out)
    return out


def check(family, count, seed, cache, tol):
    res = sdp_results(family, count, seed, cache)
    y, q_sdp, exact, ratio = res["y"], res["q"], res["exact"], res["ratio"]
    variety = VARIETY[family]
    t0 = time.perf_counter()
    q_fast = projection.project(variety, y)
    fast_seconds = time.perf_counter() - t0
    gap = np.linalg.norm(q_fast - y, axis=1) - np.linalg.norm(q_sdp - y, axis=1)
    n_bad = int(np.count_nonzero(gap[exact] > tol))
    print(f"{family}: {count} points, SDP {float(res['seconds']):.1f} s ({1e3 * float(res['seconds']) / count:.1f} ms/solve)")
    print(f"  SDP certified exact (ratio <= {projection.DEFAULT_THRESHOLD:g}): {int(exact.sum())} / {count}; "
          f"not exact: {int((~exact).sum())}; max ratio {ratio.max():.2e}, max ratio of exact {ratio[exact].max():.2e}")
    print(f"  fast ({fast_seconds:.2f} s): farther than exact SDP by > {tol:g}: {n_bad}; "
          f"max gap {gap[exact].max():.2e}, min gap {gap[exact].min():.2e}")
    if (~exact).any():
        print(f"  on the {int((~exact).sum())} non-exact frames, fast minus rounded+polished SDP distance: "
              f"max {gap[~exact].max():.2e}, min {gap[~exact].min():.2e}")
    return n_bad


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--count", type=int, default=10000)
    parser.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES)
    _common.add_seed(parser)
    parser.add_argument("--tol", type=float, default=1e-9)
    parser.add_argument("--cache", default=str(SDP_CACHE), help="directory for cached SDP results ('' disables)")
    args = _common.parse_args(parser, argv)
    bad = sum(check(f, args.count, args.seed, args.cache, args.tol) for f in args.families)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
