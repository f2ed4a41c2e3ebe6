"""Paper Fig. 12: energy vs mesh density on the twelve sphere meshes, octahedral vs odeco (PNG).

Octahedral energy grows with refinement (singular curves), odeco plateaus.
Usage: python scripts/fig12_sphere_scaling.py [--out figures/fig12_sphere_scaling.png] [--count 12] [--seed 0]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from solver_lib import pipeline
from solver_lib.mesh.io import load_mesh

SPHERES = Path(__file__).resolve().parents[2] / "shared" / "data" / "arff" / "spheres"  # ../shared


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("figures/fig12_sphere_scaling.png"))
    ap.add_argument("--data", type=Path, default=SPHERES)
    ap.add_argument("--count", type=int, default=12, help="use the COUNT coarsest spheres")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    paths = sorted(args.data.glob("sphere_r*.mesh"), key=lambda p: -float(p.stem.split("_r")[1]))[: args.count]
    rows = []
    print(f"{'mesh':18s} {'n':>7s} {'E_octahedral':>13s} {'E_odeco':>13s}")
    for path in paths:
        mesh = load_mesh(path)
        energies = {}
        for variety in ("octahedral", "odeco"):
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
