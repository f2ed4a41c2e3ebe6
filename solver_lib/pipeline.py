"""End-to-end frame field computation: mesh -> optimized field -> singular structure.

``solve`` runs the stages of a method (:data:`METHOD_STAGES`: ``"mmbo+rtr"`` = random
initialization, modified MBO, Riemannian trust region, blur-and-polish refinement), each a
:class:`Stage` of :data:`STAGES`, and returns a :class:`FieldResult`; ``fieldio.save_npz`` writes it in
the format the CLI and the Blender add-on exchange.
"""

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import options
from .core.validation import check_choice

__all__ = ["FieldResult", "solve", "solve_surface", "summary", "format_summary",
           "Cancelled", "STAGES", "METHOD_STAGES"]

#: pipeline.solve works on a copy scaled by a power of two (exact) when the bounding-box diagonal
#: is outside this range, and centred when the mesh sits farther than OFFSET_LIMIT diagonals away
#: from the origin; results are mapped back (energies x scale^-1).
UNSCALED_DIAGONAL = (1e-3, 1e3)
OFFSET_LIMIT = 1e3
#: MBO stopping tolerance when it runs alone (the paper's 1e-5) and when RTR refines its result.
MBO_TOL = 1e-5
MBO_TOL_BEFORE_RTR = 1e-3
#: iteration cap of an MBO stage followed by RTR (RTR converges from there; see docs/decisions.md, "Fewer mMBO iterations before RTR")
MBO_ITERATIONS_BEFORE_RTR = 60
#: whether an MBO stage followed by RTR also stops when its energy rises (``mbo.run_mbo``'s
#: ``stop_at_energy_rise``; docs/decisions.md, "mMBO hands over to RTR when its energy rises")
MBO_STOP_AT_ENERGY_RISE_BEFORE_RTR = True
#: L-BFGS iteration cap of the Ray et al. baseline (its iterations are cheap; it needs hundreds)
RAY_MAX_ITERATIONS = 2000


class Cancelled(Exception):
    """Raised by a progress callback to stop a run."""


@dataclass
class FieldResult:
    """A computed frame field on the vertices of a tet mesh.

    vertices (n, 3), tets (m, 4) 0-based, boundary (n,) bool (boundary vertices), normals (n, 3)
    (outward, zero inside), constrained (n,) bool (vertices held aligned), variety (its name),
    coeffs (n, 9) octahedral or (n, 15) odeco, rotations (n, 3, 3) (columns = frame axes), scales
    (n, 3) (odeco axis weights, ones for octahedral), energy_density (n,), energy (Dirichlet energy
    1/2 tr(q^T L q)), history (list of dicts: stage, iteration, energy, grad_norm, tau, seconds),
    stage_seconds, stop_reasons (optimizer stage -> why it stopped, ``optimize.result``),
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
    stop_reasons: dict = field(default_factory=dict)
    singular: object = None

    @property
    def iterations(self):
        counts = {}
        for h in self.history:
            counts[h["stage"]] = counts.get(h["stage"], 0) + 1
        return counts


@dataclass
class _Context:
    """What the stages of one :func:`solve` share: the problem and the solve's options."""

    problem: object
    seed: int
    max_iterations: int
    mbo_tol: float
    mbo_max_iterations: int
    mbo_stop_at_energy_rise: bool
    ray_max_iterations: int
    refine_budget: object
    linear_solver: str
    progress: object


def _initialize(context, q, previous):
    from .optimize import initialization

    return initialization.random_initialization(context.problem, seed=context.seed)


def _ray(context, q, previous):
    from .optimize import ray_baseline

    return ray_baseline.run_ray(context.problem, seed=context.seed, laplacian="geometric",
                                max_iterations=context.ray_max_iterations, progress=context.progress)


def _rtr(context, q, previous):
    from .optimize import rtr

    return rtr.run_rtr(context.problem, q, max_iterations=context.max_iterations, progress=context.progress)


def _mbo(variant):
    def stage(context, q, previous):
        from .optimize import mbo

        return mbo.run_mbo(context.problem, q, variant=variant, max_iterations=context.mbo_max_iterations,
                           tol=context.mbo_tol, stop_at_energy_rise=context.mbo_stop_at_energy_rise,
                           linear_solver=context.linear_solver, progress=context.progress)
    return stage


def _refine(context, q, previous):
    from .optimize import refinement

    return refinement.refine(context.problem, q, rtr_budget=context.refine_budget,
                             first_polish_iterations=len(previous.history) - 1,
                             linear_solver=context.linear_solver, progress=context.progress)


def _refine_applies(context, previous):
    # not when max_iterations cut RTR short
    return context.refine_budget != 0 and previous.converged


@dataclass(frozen=True)
class Stage:
    """One step of :func:`solve`.

    Attributes
    ----------
    run : ``run(context, q, previous)`` gets the shared :class:`_Context`, the current field q
        (n, d) (None before the first stage) and the previous stage's OptimizationResult (or
        None); it returns an OptimizationResult, or the (n, d) starting field of an
        initialization.
    applies : ``applies(context, previous)``, whether the stage runs.
    announced : whether it reports iteration 0 to ``progress`` before it starts (the refinement
        reports its rounds itself).
    start_in_history : whether its ``history[0]`` (its starting field) goes into the solve's
        history.
    """

    run: Callable
    applies: Callable = lambda context, previous: True
    announced: bool = True
    start_in_history: bool = True


#: stage name -> Stage
STAGES = {
    "init": Stage(_initialize),
    "ray": Stage(_ray),
    "mbo": Stage(_mbo("mbo")),
    "mmbo": Stage(_mbo("mmbo")),
    "hybrid": Stage(_mbo("hybrid")),
    "rtr": Stage(_rtr),
    "refine": Stage(_refine, applies=_refine_applies, announced=False, start_in_history=False),
}
#: field method (``options.FIELD_METHODS``) -> its stages, in order; methods that end with RTR
#: then try blur-and-polish rounds
METHOD_STAGES = {
    "rtr": ("init", "rtr", "refine"),
    "mbo": ("init", "mbo"),
    "mmbo": ("init", "mmbo"),
    "mbo+rtr": ("init", "mbo", "rtr", "refine"),
    "mmbo+rtr": ("init", "mmbo", "rtr", "refine"),
    "hybrid-mbo": ("init", "hybrid"),
    "ray": ("ray",),
    "ray+rtr": ("ray", "rtr", "refine"),
}
assert tuple(METHOD_STAGES) == options.FIELD_METHODS


def _check_variety(variety):
    from .varieties import Variety, variety_named

    if isinstance(variety, Variety):
        return variety
    return variety_named(check_choice(variety, "variety", options.VARIETIES))


def solve(mesh, *, variety=options.DEFAULT_VARIETY, method=options.DEFAULT_METHOD, seed=options.DEFAULT_SEED,
          max_iterations=options.DEFAULT_MAX_ITERATIONS, progress=None, singularities=True,
          crease_mode=options.DEFAULT_CREASE_MODE, crease_angle_deg=options.DEFAULT_CREASE_ANGLE,
          mbo_tol=None, mbo_max_iterations=None, ray_max_iterations=RAY_MAX_ITERATIONS,
          refine_budget=None, linear_solver=options.DEFAULT_LINEAR_SOLVER):
    """Compute a smooth boundary-aligned frame field on ``mesh``.

    Parameters
    ----------
    mesh : TetMesh with n vertices and m tets.
    variety : Variety or its name (``options.VARIETIES``).
    method : ``options.FIELD_METHODS``; its stages are :data:`METHOD_STAGES` ``[method]``.
    seed : integer in [0, ``options.SEED_MAX``] of the random initialization.
    max_iterations : cap on the iterations of RTR and of an MBO stage that ends the method.
    progress : ``progress(stage, iteration, energy, tau)``, called once per iteration; raising
        (e.g. :class:`Cancelled`) stops the run and propagates.
    singularities : whether to extract the singular curves.
    crease_mode, crease_angle_deg : boundary vertices on sharp creases (``TetMesh.alignment``).
    mbo_tol, mbo_max_iterations : an MBO stage stops at relative change ``mbo_tol`` or after
        ``mbo_max_iterations``; by default 1e-5 and ``max_iterations`` when it is the last stage,
        and 1e-3 and 60 when RTR follows it (RTR then converges quadratically to the same minimum;
        measured on the sphere meshes). Before RTR it also stops once its energy rises, and hands
        over the lower iterate (:data:`MBO_STOP_AT_ENERGY_RISE_BEFORE_RTR`).
    ray_max_iterations : L-BFGS cap of the Ray et al. baseline.
    refine_budget : RTR iterations of the blur-and-polish rounds (``refinement.refine``) that
        methods ending with RTR run if RTR converged within ``max_iterations`` (default
        ``refinement.default_rtr_budget``: many rounds on small meshes, none on ~20k vertices; 0
        turns them off). They only ever lower the energy.
    linear_solver : the MBO diffusion solver, ``options.LINEAR_SOLVERS``.

    Returns
    -------
    FieldResult
        coeffs (n, d), rotations (n, 3, 3), scales (n, 3), ...; ``stop_reasons`` says why each
        optimizer stage stopped.

    Notes
    -----
    Any scale and offset give the same field: a mesh whose bounding-box diagonal is outside
    ``UNSCALED_DIAGONAL`` is solved on a copy scaled by a power of two, one farther than
    ``OFFSET_LIMIT`` diagonals from the origin on a centred copy; energies, densities, history and
    curves are reported in the input's units. Progress reports the stages "operators", then the
    optimizer stages, then "singularities", each with iteration 0 at its start.
    """
    from .mesh import fem
    from .optimize.problem import FieldProblem
    from .optimize.result import OptimizationResult

    variety = _check_variety(variety)
    options.SolveOptions.check(method=method, crease_mode=crease_mode, max_iterations=max_iterations, seed=seed,
                               refine_budget=refine_budget)
    if method in options.RAY_METHODS and not variety.supports_ray_baseline:
        raise ValueError("the Ray et al. baseline supports only the octahedral variety")

    stage_seconds = {}
    history = []
    stop_reasons = {}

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
        work, variety, crease_mode=crease_mode, crease_angle_deg=crease_angle_deg))
    stages = METHOD_STAGES[method]
    rtr_follows = "rtr" in stages
    if mbo_tol is None:
        mbo_tol = MBO_TOL_BEFORE_RTR if rtr_follows else MBO_TOL
    if mbo_max_iterations is None:
        mbo_max_iterations = min(MBO_ITERATIONS_BEFORE_RTR, max_iterations) if rtr_follows else max_iterations
    context = _Context(problem=problem, seed=int(seed), max_iterations=max_iterations, mbo_tol=mbo_tol,
                       mbo_max_iterations=mbo_max_iterations,
                       mbo_stop_at_energy_rise=rtr_follows and MBO_STOP_AT_ENERGY_RISE_BEFORE_RTR,
                       ray_max_iterations=ray_max_iterations,
                       refine_budget=refine_budget, linear_solver=linear_solver, progress=progress)
    q, previous = None, None
    for name in stages:
        stage = STAGES[name]
        if not stage.applies(context, previous):
            continue
        if progress is not None and stage.announced:
            progress(name, 0, None, None)
        out = timed(name, lambda: stage.run(context, q, previous))
        if not isinstance(out, OptimizationResult):  # an initialization
            q = out
            continue
        q, previous = out.coeffs, out
        stop_reasons[name] = out.stop_reason
        history.extend({"stage": name, **h} for h in out.history[0 if stage.start_in_history else 1:])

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
        normals=work.vertex_normals, constrained=problem.constrained, variety=variety.name, method=method,
        seed=int(seed), coeffs=q, rotations=rotations, scales=scales, energy_density=density,
        energy=energy, history=history, stage_seconds=stage_seconds, stop_reasons=stop_reasons,
        singular=structure,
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


def solve_surface(vertices, triangles, *, tet_size=options.DEFAULT_TET_SIZE, max_tets=None, epsilon=None,
                  optimize=True, simplify=True, progress=None, **solve_options):
    """Tetrahedralize a triangle surface with fTetWild (``mesh.io.tetrahedralize``), then :func:`solve`.

    Parameters
    ----------
    vertices : (k, 3) array.
    triangles : (t, 3) int array.
    tet_size, max_tets, epsilon, optimize, simplify : go to ``mesh.tetrahedralize.tetrahedralize``
        (``max_tets`` default ``options.DEFAULT_MAX_TETS``).
    progress : as in :func:`solve`; the stage ``tetrahedralize`` is reported first.
    **solve_options : keyword options of :func:`solve`.

    Returns
    -------
    FieldResult
        as :func:`solve`'s; ``stage_seconds`` starts with ``tetrahedralize``.
    """
    from .mesh.tetrahedralize import tetrahedralize

    if progress is not None:
        progress("tetrahedralize", 0, None, None)
    t0 = time.perf_counter()
    mesh = tetrahedralize(vertices, triangles, tet_size=tet_size,
                          max_tets=options.DEFAULT_MAX_TETS if max_tets is None else max_tets,
                          epsilon=epsilon, optimize=optimize, simplify=simplify)
    seconds = time.perf_counter() - t0
    result = solve(mesh, progress=progress, **solve_options)
    result.stage_seconds = {"tetrahedralize": seconds, **result.stage_seconds}
    return result


def summary(result):
    """JSON-ready summary: sizes, energy, iterations, stop reasons and seconds per stage, singular
    structure."""
    out = {
        "vertices": int(len(result.vertices)), "tets": int(len(result.tets)),
        "boundary_vertices": int(np.count_nonzero(result.boundary)),
        "constrained_vertices": int(np.count_nonzero(result.constrained)),
        "variety": result.variety, "method": result.method, "seed": result.seed,
        "energy": result.energy, "iterations": result.iterations, "stop_reasons": dict(result.stop_reasons),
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
    if s.get("stop_reasons"):
        lines.append("stopped: " + "; ".join(f"{k} {v}" for k, v in s["stop_reasons"].items()))
    if "singularities" in s:
        g = s["singularities"]
        lines.append(f"singular curves: {g['curves']} (valence3 {g['valence3_curves']}, valence5 "
                     f"{g['valence5_curves']}, irregular {g['irregular_curves']}), junctions {g['junctions']}")
    return "\n".join(lines)
