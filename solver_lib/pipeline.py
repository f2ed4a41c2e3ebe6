"""End-to-end frame field computation: mesh -> optimized field -> singular structure.

``solve`` composes the optimizers by method name (``"mmbo+rtr"`` = modified MBO, then Riemannian
trust-region refinement) and returns a :class:`FieldResult`; ``fieldio.save_npz`` writes it in
the format the CLI and the Blender add-on exchange.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from . import options
from .core.validation import check_choice

__all__ = ["METHODS", "VARIETIES", "FieldResult", "solve", "solve_surface", "summary", "format_summary",
           "Cancelled"]

METHODS = options.FIELD_METHODS
VARIETIES = options.VARIETIES
DEFAULT_MAX_ITERATIONS = options.DEFAULT_MAX_ITERATIONS
DEFAULT_CREASE_ANGLE = options.DEFAULT_CREASE_ANGLE
SEED_MAX = options.SEED_MAX
#: pipeline.solve works on a copy scaled by a power of two (exact) when the bounding-box diagonal
#: is outside this range, and centred when the mesh sits farther than OFFSET_LIMIT diagonals away
#: from the origin; results are mapped back (energies x scale^-1).
UNSCALED_DIAGONAL = (1e-3, 1e3)
OFFSET_LIMIT = 1e3
#: MBO stopping tolerance when it runs alone (the paper's 1e-5) and when RTR refines its result.
MBO_TOL = 1e-5
MBO_TOL_BEFORE_RTR = 1e-3
#: iteration cap of an MBO stage followed by RTR (RTR converges from there; see README)
MBO_ITERATIONS_BEFORE_RTR = 60
#: L-BFGS iteration cap of the Ray et al. baseline (its iterations are cheap; it needs hundreds)
RAY_MAX_ITERATIONS = 2000


class Cancelled(Exception):
    """Raised by a progress callback to stop a run."""


@dataclass
class FieldResult:
    """A computed frame field on the vertices of a tet mesh.

    vertices (n, 3), tets (m, 4) 0-based, boundary (n,) bool (boundary vertices), normals (n, 3)
    (outward, zero inside), constrained (n,) bool (vertices held aligned), coeffs (n, 9) octahedral or
    (n, 15) odeco, rotations (n, 3, 3) (columns = frame axes), scales (n, 3) (odeco axis weights,
    ones for octahedral), energy_density (n,), energy (Dirichlet energy 1/2 tr(q^T L q)),
    history (list of dicts: stage, iteration, energy, grad_norm, tau, seconds), stage_seconds,
    singular (``singularities.SingularStructure`` or None).
    """

    vertices: np.ndarray
    tets: np.ndarray
    boundary: np.ndarray
    normals: np.ndarray
    constrained: np.ndarray
    variety: str
    method: str
    seed: int
    coeffs: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray
    energy_density: np.ndarray
    energy: float
    history: list = field(default_factory=list)
    stage_seconds: dict = field(default_factory=dict)
    singular: object = None

    @property
    def iterations(self):
        counts = {}
        for h in self.history:
            counts[h["stage"]] = counts.get(h["stage"], 0) + 1
        return counts


def _stages(method):
    if method == "ray":
        return ["ray"]
    if method == "ray+rtr":
        return ["ray", "rtr"]
    if method == "rtr":
        return ["init", "rtr"]
    first, _, second = method.partition("+")
    first = {"hybrid-mbo": "hybrid"}.get(first, first)
    return ["init", first] + ([second] if second else [])


def solve(mesh, variety="octahedral", method="mmbo+rtr", seed=0, max_iterations=DEFAULT_MAX_ITERATIONS,
          progress=None, singularities=True, crease_mode="exclude", crease_angle_deg=DEFAULT_CREASE_ANGLE,
          mbo_tol=None, mbo_max_iterations=None, ray_max_iterations=RAY_MAX_ITERATIONS,
          refine_budget=None, linear_solver="iterative"):
    """Compute a smooth boundary-aligned frame field on ``mesh`` (a ``tetmesh.TetMesh``).

    progress(stage, iteration, energy, tau) is called once per iteration; raising (e.g.
    :class:`Cancelled`) stops the run and propagates.

    An MBO stage stops at relative change ``mbo_tol`` or after ``mbo_max_iterations``; by default
    1e-5 and ``max_iterations`` when it is the last stage, and 1e-3 and 60 when RTR follows it
    (RTR then converges quadratically to the same minimum; measured on the sphere meshes).
    The Ray et al. baseline runs L-BFGS for at most ``ray_max_iterations``.

    Methods that end with RTR then run blur-and-polish rounds (``refinement.refine``) within
    ``refine_budget`` RTR iterations (default ``refinement.default_rtr_budget``: many rounds on
    small meshes, none on ~20k vertices; 0 turns them off), if RTR converged within
    ``max_iterations``. They only ever lower the energy.

    Any scale and offset give the same field: a mesh whose bounding-box diagonal is outside
    ``UNSCALED_DIAGONAL`` is solved on a copy scaled by a power of two, one farther than
    ``OFFSET_LIMIT`` diagonals from the origin on a centred copy; energies, densities, history and
    curves are reported in the input's units. Progress reports the stages "operators", then the
    optimizer stages, then "singularities", each with iteration 0 at its start.
    """
    from .mesh import fem
    from .optimize import initialization, mbo, ray_baseline, refinement, rtr
    from .optimize.problem import FieldProblem

    check_choice(variety, "variety", VARIETIES)
    check_choice(method, "method", METHODS)
    check_choice(crease_mode, "crease mode", ("exclude", "tangent", "none"))
    if int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= SEED_MAX:
        raise ValueError(f"seed must be an integer in [0, {SEED_MAX}], got {seed!r}")
    if refine_budget is not None and int(refine_budget) < 0:
        raise ValueError(f"refine_budget must be >= 0, got {refine_budget}")
    if variety == "odeco" and method.startswith("ray"):
        raise ValueError("the Ray et al. baseline supports only the octahedral variety")

    stage_seconds = {}
    history = []

    def timed(name, fn):
        t0 = time.perf_counter()
        out = fn()
        stage_seconds[name] = stage_seconds.get(name, 0.0) + time.perf_counter() - t0
        return out

    work, scale, offset = _working_mesh(mesh)
    user_progress = progress
    if user_progress is not None and scale != 1.0:
        def progress(stage, iteration, energy, tau):
            return user_progress(stage, iteration, None if energy is None else energy / scale,
                                 None if tau is None else tau / scale ** 2)
    if progress is not None:
        progress("operators", 0, None, None)
    problem = timed("operators", lambda: FieldProblem(
        work, variety=variety, crease_mode=crease_mode, crease_angle_deg=crease_angle_deg))
    q = None
    stages = _stages(method)
    refined = stages[-1] == "rtr"
    if mbo_tol is None:
        mbo_tol = MBO_TOL_BEFORE_RTR if refined else MBO_TOL
    if mbo_max_iterations is None:
        mbo_max_iterations = min(MBO_ITERATIONS_BEFORE_RTR, max_iterations) if refined else max_iterations
    for stage in stages:
        if progress is not None:
            progress(stage, 0, None, None)
        if stage == "init":
            q = timed("init", lambda: initialization.random_initialization(problem, seed))
            continue
        if stage == "ray":
            out = timed("ray", lambda: ray_baseline.run_ray(
                problem, seed=seed, laplacian="geometric", max_iterations=ray_max_iterations, progress=progress))
        elif stage == "rtr":
            out = timed("rtr", lambda: rtr.run_rtr(problem, q, max_iterations=max_iterations, progress=progress))
        else:
            out = timed(stage, lambda: mbo.run_mbo(
                problem, q, variant=stage, max_iterations=mbo_max_iterations, tol=mbo_tol, progress=progress,
                linear_solver=linear_solver))
        q = out.coeffs
        history.extend({"stage": stage, **h} for h in out.history)
    if refined and refine_budget != 0 and out.converged:  # not when max_iterations cut RTR short
        polish_iterations = len(out.history) - 1
        out = timed("refine", lambda: refinement.refine(
            problem, q, rtr_budget=refine_budget, first_polish_iterations=polish_iterations,
            progress=progress, linear_solver=linear_solver))
        q = out.coeffs
        history.extend({"stage": "refine", **h} for h in out.history[1:])

    rotations, scales = problem.frames(q)
    L = problem.L
    energy = float(fem.dirichlet_energy(L, q)) / scale
    density = fem.energy_density(work, q) * scale ** 2
    if scale != 1.0:
        for h in history:
            if h.get("energy") is not None:
                h["energy"] = h["energy"] / scale
            if h.get("tau") is not None:
                h["tau"] = h["tau"] / scale ** 2
    structure = None
    if singularities:
        from .analysis.singularities import extract_singularities

        if progress is not None:
            progress("singularities", 0, None, None)
        structure = timed("singularities", lambda: extract_singularities(
            work.vertices, work.tets, rotations, faces=work.faces, face_tets=work.face_tets))
        if work is not mesh:
            structure = _map_back(structure, scale, offset)
    return FieldResult(
        vertices=mesh.vertices, tets=mesh.tets, boundary=mesh.boundary_vertices,
        normals=work.vertex_normals, constrained=problem.constrained, variety=variety, method=method,
        seed=int(seed), coeffs=q, rotations=rotations, scales=scales, energy_density=density,
        energy=energy, history=history, stage_seconds=stage_seconds, singular=structure,
    )


def _working_mesh(mesh):
    """``(work, scale, offset)``: ``mesh`` itself (scale 1, offset 0) or its similar copy with
    coordinates ``(vertices - offset) * scale`` of moderate size, for the operators."""
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    diag = float(np.linalg.norm(hi - lo))
    center = 0.5 * (lo + hi)
    scale = 1.0
    if not UNSCALED_DIAGONAL[0] <= diag <= UNSCALED_DIAGONAL[1]:
        scale = float(2.0 ** -np.round(np.log2(diag)))
    shifted = float(np.max(np.abs(center))) > OFFSET_LIMIT * diag
    offset = center if shifted else np.zeros(3)
    if scale == 1.0 and not shifted:
        return mesh, 1.0, offset
    return mesh.similar(scale, offset), scale, offset


def _map_back(structure, scale, offset):
    """A singular structure found on the working copy, in the input mesh's coordinates."""
    import dataclasses

    return dataclasses.replace(
        structure, curves=[np.asarray(c) / scale + offset for c in structure.curves],
        curve_lengths=np.asarray(structure.curve_lengths) / scale,
        junctions=np.asarray(structure.junctions).reshape(-1, 3) / scale + offset)


def solve_surface(vertices, triangles, *, tet_size=0.05, max_tets=None, epsilon=None,
                  optimize=True, progress=None, **options):
    """Tetrahedralize a triangle surface with fTetWild (``mesh_io.tetrahedralize``), then :func:`solve`.

    vertices (k, 3), triangles (t, 3). ``tet_size``, ``max_tets`` (default
    ``mesh_io.DEFAULT_MAX_TETS``), ``epsilon`` and ``optimize`` go to ``mesh_io.tetrahedralize``;
    the stage ``tetrahedralize`` is reported to ``progress`` and timed in ``stage_seconds``.
    """
    from .mesh.tetrahedralize import DEFAULT_MAX_TETS, tetrahedralize

    if progress is not None:
        progress("tetrahedralize", 0, None, None)
    t0 = time.perf_counter()
    mesh = tetrahedralize(vertices, triangles, tet_size=tet_size,
                          max_tets=DEFAULT_MAX_TETS if max_tets is None else max_tets,
                          epsilon=epsilon, optimize=optimize)
    seconds = time.perf_counter() - t0
    result = solve(mesh, progress=progress, **options)
    result.stage_seconds = {"tetrahedralize": seconds, **result.stage_seconds}
    return result


def summary(result):
    """JSON-ready summary: sizes, energy, iterations and seconds per stage, singular structure."""
    out = {
        "vertices": int(len(result.vertices)), "tets": int(len(result.tets)),
        "boundary_vertices": int(np.count_nonzero(result.boundary)),
        "constrained_vertices": int(np.count_nonzero(result.constrained)),
        "variety": result.variety, "method": result.method, "seed": result.seed,
        "energy": result.energy, "iterations": result.iterations,
        "seconds": {k: round(v, 4) for k, v in result.stage_seconds.items()},
    }
    from .analysis.report import field_report

    # counts and lengths per curve type, junctions, energy-density and (odeco) anisotropy statistics
    report = field_report(result.singular, energy_density=result.energy_density, coeffs=result.coeffs)
    out["energy_density"] = report.pop("energy_density")
    if "anisotropy" in report:
        out["anisotropy"] = report.pop("anisotropy")
    if result.singular is not None:
        out["singularities"] = report
    return out


def format_summary(s):
    """Short human-readable text of a :func:`summary` dict."""
    lines = [f"{s['vertices']} vertices, {s['tets']} tets; {s['variety']} {s['method']}: energy {s['energy']:.6g}",
             "seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in s["seconds"].items())]
    if "singularities" in s:
        g = s["singularities"]
        lines.append(f"singular curves: {g['curves']} (valence3 {g['valence3_curves']}, valence5 "
                     f"{g['valence5_curves']}, irregular {g['irregular_curves']}), junctions {g['junctions']}")
    return "\n".join(lines)
