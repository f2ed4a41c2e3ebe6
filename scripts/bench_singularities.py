"""Time singular-structure extraction (and streamline tracing) on a tet mesh with a smooth-ish field.

Usage: .venv/bin/python scripts/bench_singularities.py [--mesh PATH] [--seed S] [--turns T]

The field is ``R(x) = exp(w(x)) Rz(sum_k s_k theta_k(x) / 4)``: ``w`` is a smooth function of
position (a few sines with random phases, about ``--turns`` radians of turning across the mesh) and
``theta_k`` is the angle around the k-th of ``--lines`` random lines parallel to z, with random signs
s_k = +-1, so the field has that many valence-3/5 singular curves (plus whatever the discretisation adds).
"""

import time

import numpy as np

import _common
from solver_lib.analysis import singularities, streamlines
from solver_lib.mesh.topology import face_topology
from solver_lib.core.rotations import exp_so3, rotation_about_z
from solver_lib.mesh.io import read_medit


def smooth_field(vertices, turns, lines, seed):
    rng = np.random.default_rng(seed)
    x = (vertices - vertices.mean(0)) / np.ptp(vertices, axis=0).max()
    w = np.zeros_like(x)
    for _ in range(3):
        k = rng.normal(size=(3, 3)) * 2.0
        phase = rng.uniform(0, 2 * np.pi, size=3)
        w += np.sin(x @ k + phase)
    lo, hi = vertices.min(0), vertices.max(0)
    centres = lo[:2] + (hi[:2] - lo[:2]) * rng.uniform(0.2, 0.8, size=(lines, 2))
    signs = rng.choice([-1.0, 1.0], size=lines)
    twist = sum(s * np.arctan2(vertices[:, 1] - c[1], vertices[:, 0] - c[0]) for s, c in zip(signs, centres))
    return exp_so3(w * (turns / 3.0)) @ rotation_about_z(np.asarray(twist, dtype=np.float64) / 4.0)


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    _common.add_mesh(parser, default="hilbert")
    _common.add_seed(parser)
    parser.add_argument("--turns", type=float, default=3.0)
    parser.add_argument("--lines", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=3)
    args = _common.parse_args(parser, argv)

    t0 = time.perf_counter()
    vertices, tets = read_medit(args.mesh)
    t_load = time.perf_counter() - t0
    # Make tets positively oriented (the solver expects it; extraction does not depend on it).
    p = vertices[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    tets[vol < 0] = tets[vol < 0][:, [1, 0, 2, 3]]
    rotations = smooth_field(vertices, args.turns, args.lines, args.seed)
    print(f"mesh {args.mesh}: {len(vertices)} vertices, {len(tets)} tets (read in {t_load:.2f} s)")

    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        structure = singularities.extract_singularities(vertices, tets, rotations)
        times.append(time.perf_counter() - t0)
    print(f"extract_singularities: best {min(times):.3f} s, mean {np.mean(times):.3f} s over {args.repeat} runs")
    t0 = time.perf_counter()
    faces, face_tets, _ = face_topology(tets, len(vertices))
    t_faces = time.perf_counter() - t0
    t0 = time.perf_counter()
    singularities.face_holonomies(rotations, faces, n_vertices=len(vertices))
    t_hol = time.perf_counter() - t0
    print(f"  of which: faces/adjacency {t_faces:.3f} s, matchings+holonomy {t_hol:.3f} s")
    print("summary:", structure.summary())

    seeds = streamlines.seeds_near_curves(structure.curves, spacing=None, offset=None, vertices=vertices, tets=tets)
    seeds = seeds[:200]
    t0 = time.perf_counter()
    lines = streamlines.frame_streamlines(vertices, tets, rotations, seeds, max_steps=200)
    t_stream = time.perf_counter() - t0
    print(f"frame_streamlines: {len(lines.polylines)} polylines from {len(seeds)} seeds, 200 steps max, {t_stream:.3f} s")


if __name__ == "__main__":
    main()
