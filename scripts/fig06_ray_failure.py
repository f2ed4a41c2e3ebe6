"""Fig. 6: a case where Ray et al.'s approximate projection misses the nearest octahedral frame.

Projects --count Gaussian points of R^9 with Ray's method (5 seeds, step 1/8) and with the exact
projector (fast path, certified against the SDP in scripts/check_projection_exactness.py), reports
how often Ray is farther than exact by more than 1e-6 and the largest gap, and draws the case with
the largest gap: the target and the two projected polynomials as spherical surfaces
r = 1 + c f(x), coloured by f.

    .venv/bin/python scripts/fig06_ray_failure.py --count 100000
"""

import numpy as np

import _common
from solver_lib import projection
from solver_lib.varieties import OCTAHEDRAL
from solver_lib.core import spherical_harmonics as sh


def sphere_surface(ax, coeffs, title, scale=0.35, resolution=90):
    theta, phi = np.meshgrid(np.linspace(0, np.pi, resolution), np.linspace(0, 2 * np.pi, 2 * resolution))
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    f = sh.evaluate(coeffs, d.reshape(-1, 3)).reshape(theta.shape)
    f = f / np.abs(f).max()
    r = 1.0 + scale * f
    import matplotlib.cm as cm

    ax.plot_surface(r * d[..., 0], r * d[..., 1], r * d[..., 2], facecolors=cm.coolwarm(0.5 + 0.5 * f),
                    rstride=1, cstride=1, linewidth=0, antialiased=False, shade=False)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    ax.set_title(title, fontsize=10)


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--count", type=int, default=100000)
    _common.add_seed(parser)
    _common.add_out(parser, __file__)
    args = _common.parse_args(parser, argv)

    rng = np.random.default_rng(args.seed)
    y = rng.standard_normal((args.count, 9))
    q_ray = projection.project(OCTAHEDRAL, y, method="ray")
    q = projection.project(OCTAHEDRAL, y)
    gap = np.linalg.norm(q_ray - y, axis=1) - np.linalg.norm(q - y, axis=1)
    bad = gap > 1e-6
    print(f"Ray vs exact on {args.count} Gaussian points: {int(bad.sum())} farther by > 1e-6 "
          f"({100 * bad.mean():.2f}%); largest gap {gap.max():.4f}; min gap {gap.min():.1e}")
    i = int(np.argmax(gap))
    # confirm the shown case with the SDP certificate
    q_sdp, cert = projection.project(OCTAHEDRAL, y[i:i + 1], method="sdp", return_certificate=True)
    d_sdp = float(np.linalg.norm(q_sdp[0] - y[i]))
    print(f"shown case {i}: |y - q_exact| = {np.linalg.norm(q[i] - y[i]):.6f} (SDP {d_sdp:.6f}, ratio "
          f"{cert.ratio[0]:.1e}), |y - q_ray| = {np.linalg.norm(q_ray[i] - y[i]):.6f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.6))
    panels = [(y[i], "target y"),
              (q[i], f"exact projection\n|q - y| = {np.linalg.norm(q[i] - y[i]):.4f}"),
              (q_ray[i], f"Ray et al. projection\n|q - y| = {np.linalg.norm(q_ray[i] - y[i]):.4f}")]
    for k, (c, title) in enumerate(panels):
        sphere_surface(fig.add_subplot(1, 3, k + 1, projection="3d"), c, title)
    fig.suptitle(f"Ray's projection is farther than exact by more than 1e-6 in {int(bad.sum())} of {args.count} cases")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    path = args.out / "fig06_ray_failure.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
