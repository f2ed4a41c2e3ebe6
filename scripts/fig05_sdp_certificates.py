"""Fig. 5: histograms of the SDP certificate lambda_2 / lambda_1 (log scale) for three target families.

Octahedral (Gaussian in R^9), odeco (Gaussian in R^15) and odeco-positive (random positive quartics
sum_j (x^T A_j x)^2). A ratio near 0 means the SDP optimum is rank one, i.e. the projection is exact;
the dashed line is the exactness threshold. Uses the SDP cache of scripts/check_projection_exactness.py
when present (same --count/--seed), otherwise solves (slow; progress on stderr).

    .venv/bin/python scripts/fig05_sdp_certificates.py --count 10000
    .venv/bin/python scripts/fig05_sdp_certificates.py --count 200 --out /tmp/figs   # quick
"""

import numpy as np

import _common
from check_projection_exactness import FAMILIES, SDP_CACHE, sdp_results
from solver_lib.projection import DEFAULT_THRESHOLD


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--count", type=int, default=10000, help="points per family (paper: 100000)")
    _common.add_seed(parser)
    _common.add_out(parser, __file__)
    parser.add_argument("--cache", default=str(SDP_CACHE), help="directory for cached SDP results ('' disables)")
    args = _common.parse_args(parser, argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharey=False)
    floor = 1e-16  # ratios that are exactly 0 are drawn at the floor
    bins = np.logspace(-16, 0, 65)
    for ax, family in zip(axes, FAMILIES):
        res = sdp_results(family, args.count, args.seed, args.cache)
        ratio = np.clip(res["ratio"], floor, 1.0)
        n_bad = int(np.count_nonzero(~res["exact"]))
        ax.hist(ratio, bins=bins, color="tab:blue")
        ax.axvline(DEFAULT_THRESHOLD, color="k", ls="--", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\lambda_2 / \lambda_1$")
        ax.set_title(f"{family}: {n_bad} of {args.count} not exact")
        print(f"{family}: {args.count} points, {n_bad} not exact (ratio > {DEFAULT_THRESHOLD:g}); "
              f"median ratio {np.median(res['ratio']):.2e}, max {res['ratio'].max():.2e}; "
              f"SDP time {float(res['seconds']):.1f} s")
    axes[0].set_ylabel("count")
    fig.tight_layout()
    path = args.out / "fig05_sdp_certificates.png"
    fig.savefig(path, dpi=130)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
