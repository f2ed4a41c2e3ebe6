"""Paper Fig. 12: energy vs mesh density on the twelve sphere meshes, octahedral vs odeco (PNG).

Octahedral energy grows with refinement (singular curves), odeco plateaus.
Usage: python scripts/fig12_sphere_scaling.py [--mesh PATH ...] [--count 12] [--seed 0] [--out DIR]
Writes fig12_sphere_scaling.png into --out.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import _common  # noqa: E402
from solver_lib import options, pipeline  # noqa: E402
from solver_lib.mesh.io import load_mesh  # noqa: E402


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    _common.add_mesh(ap, default="spheres", many=True)
    ap.add_argument("--count", type=int, default=12, help="use the COUNT smallest meshes")
    _common.add_seed(ap)
    _common.add_out(ap, __file__)
    args = _common.parse_args(ap, argv)
    paths = sorted(args.mesh, key=lambda p: p.stat().st_size)[: args.count]
    rows = []
    print(f"{'mesh':18s} {'n':>7s} {'E_octahedral':>13s} {'E_odeco':>13s}")
    for path in paths:
        mesh = load_mesh(path)
        energies = {}
        for variety in options.VARIETIES:
            energies[variety] = pipeline.solve(mesh, variety=variety, method="mmbo+rtr", seed=args.seed,
                                               singularities=False).energy
        rows.append((mesh.n_vertices, energies["octahedral"], energies["odeco"]))
        print(f"{path.name:18s} {mesh.n_vertices:7d} {energies['octahedral']:13.6g} {energies['odeco']:13.6g}", flush=True)
    n, e_oct, e_odeco = zip(*rows)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(n, e_oct, "o-", label="octahedral")
    ax.plot(n, e_odeco, "s-", label="odeco")
    ax.set_xscale("log")
    ax.set_xlabel("vertices")
    ax.set_ylabel("Dirichlet energy (mmbo+rtr)")
    ax.set_title("Unit-ball meshes of increasing density")
    ax.legend()
    fig.tight_layout()
    path = args.out / "fig12_sphere_scaling.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
