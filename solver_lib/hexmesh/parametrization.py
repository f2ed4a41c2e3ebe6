"""Seamless parametrization: a map per tet corner guided by the combed frames.

Unknowns are the parameter values ``x`` (N, 3) of corner groups: the corners of one vertex that
are glued through non-cut faces share a variable (constraints eliminated by identification). The
map is linear on each tet, ``u_t(p) = sum_k lambda_k(p) x[group[t, k]]``, and minimizes

    sum_t vol_t |grad u_t - F_t^T / h|_F^2

(F_t the combed frame, h the hex size) subject to linear constraints ``C x = d``:

* each cut face f with tets (t0, t1) carries a transition ``u_t1 = R_f u_t0 + t_f`` with ``R_f`` its
  combed matching; ``t_f`` is eliminated, leaving the rotated edge-vector equations;
* on each boundary face one coordinate is constant: the one along the frame axis closest to the
  normal, except where the two faces of a sharp crease would hold the same one
  (:mod:`crease_axes` gives one of them another axis, or leaves it free).

Singular edges follow a rotation axis by the transition equations around them. The integer
conditions (translations, the two transverse coordinates of singular vertices, the boundary
coordinates) are linear forms ``L x`` handled by :mod:`rounding`.

Constrained least squares with redundant constraints (they are: e.g. a boundary patch repeats its
plane on every face) is solved by eliminating the constraints and running AMG-preconditioned CG
on the SPD system left (``solver="iterative"``, :mod:`map_solver`), or, as the exact reference,
by the method of multipliers on one sparse factorization of ``A^T A + rho C^T C``
(``solver="direct"``); both end with ``|C x - d|_inf`` below a tolerance, so constraints hold
exactly up to that tolerance, not as a penalty.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from ..core.linear_solvers import least_squares_residual, sparse_product
from ..mesh.fem import barycentric_gradients
from . import map_solver
from .crease_axes import MIN_CHANGED_ALIGNMENT, boundary_axes
from .curve_ends import FLIP_DET, TANGENTIAL_FLIP_SLACK, tangential_end_faces
from .tet_frames import GROUP

__all__ = ["SeamlessProblem", "Solution", "corner_groups", "build_problem", "identification_basis", "FORM_KINDS",
           "SOLVERS"]

FORM_KINDS = ("translation", "singular", "boundary")
#: the linear solvers of :meth:`SeamlessProblem.solve`
SOLVERS = ("iterative", "direct")


def _local_index(tets, t, v):
    """Local index (0..3) of global vertex v (k,) in tets t (k,)."""
    return np.argmax(tets[t] == v[:, None], axis=1)


def corner_groups(tets, faces, face_tets, glued):
    """Group id (m, 4) of each tet corner: corners of a vertex joined through glued faces.

    glued : (F,) bool, interior faces without a transition. Returns (groups, n_groups).
    """
    m = len(tets)
    f = np.flatnonzero(glued)
    t0, t1 = face_tets[f, 0], face_tets[f, 1]
    rows, cols = [], []
    for c in range(3):
        v = faces[f, c]
        rows.append(4 * t0 + _local_index(tets, t0, v))
        cols.append(4 * t1 + _local_index(tets, t1, v))
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(4 * m, 4 * m))
    n, labels = csgraph.connected_components(graph, directed=False)
    return labels.reshape(m, 4).astype(np.int64), int(n)


def _signed_permutation(R):
    """Column index (..., 3) and sign (..., 3) of the single nonzero in each row of signed
    permutation matrices R (..., 3, 3)."""
    col = np.argmax(np.abs(R), axis=-1)
    sign = np.take_along_axis(R, col[..., None], axis=-1)[..., 0]
    return col, np.rint(sign)


@dataclass
class SeamlessProblem:
    """The sparse least-squares problem of the seamless map.

    A (9m, 3N), b (9m,): energy rows; C (r, 3N), d (r,): exact constraints;
    forms (q, 3N): integer forms, form_kind (q,) index into :data:`FORM_KINDS`;
    groups (m, 4), n_groups; grads (m, 4, 3) barycentric gradients;
    cut_faces (c,), cut_groups (c, 2, 3) groups of the face vertices in t0 and t1,
    cut_rotation (c, 3, 3): ``u_t1 = R u_t0 + t``; basis (3N, n) 0/1 matrix, ``x = basis @ y``
    over the unknowns left once variables equated by a two-term constraint are merged.
    """

    A: sp.csr_matrix
    b: np.ndarray
    C: sp.csr_matrix
    d: np.ndarray
    forms: sp.csr_matrix
    form_kind: np.ndarray
    groups: np.ndarray
    n_groups: int
    grads: np.ndarray
    cut_faces: np.ndarray
    cut_groups: np.ndarray
    cut_rotation: np.ndarray
    basis: sp.csr_matrix = None
    #: what build_problem(tangential_ends="auto") decided (None: no tangential curve ends)
    tangential_planes: dict = None
    #: what :func:`_assemble_axes` decided (None: the crease rule changes no boundary axis)
    crease_rule: dict = None
    _reduced: tuple = field(default=None, repr=False)
    _iterative: object = field(default=None, repr=False)

    def __post_init__(self):
        if self.basis is None:
            self.basis = identification_basis(self.C, self.d)

    def jacobians(self, x):
        """(m, 3, 3) gradient of the map on each tet, ``J[t, i, j] = d u_i / d p_j``."""
        return np.einsum("tki,tkj->tij", x[self.groups], self.grads)

    def translations(self, x):
        """(c, 3) translation ``t_f = x[b0] - R x[a0]`` of every cut face."""
        a0, b0 = self.cut_groups[:, 0, 0], self.cut_groups[:, 1, 0]
        return x[b0] - np.einsum("fij,fj->fi", self.cut_rotation, x[a0])

    def solve(self, forms=None, values=None, *, solver="iterative", tol=1e-10, max_iterations=400, rho=1e4, stall=5,
              probes=0, seed=0, start=None, check=None):
        """Minimize ``|A x - b|^2`` subject to ``C x = d`` and ``forms x = values``.

        Parameters
        ----------
        forms : optional (k, 3N) sparse rows fixed to ``values`` (k,) on top of the problem's own
            constraints (the rounding fixes integer forms this way)
        solver : "iterative" (constraint elimination and AMG-preconditioned CG, :mod:`map_solver`)
            or "direct" (the exact reference described below)
        start : optional (N, 3) map to start CG from (the previous solve's; iterative only)
        check : optional callable(), called between iterations (may raise to cancel; iterative)
        tol : the solve ends once ``max |M x - (d, values)|`` is below this (M: all constraint rows)
        stall : ... or once that residual has not halved over this many iterations (inconsistent
            constraints)
        probes : if > 0 and the constraints are met, also return this many random directions in
            their null space (seeded by ``seed``); a form is fixed by the constraints iff it is
            zero on them

        The unknowns are first reduced by the problem's ``basis`` (``x = B y``: variables equal by
        a two-term constraint share one unknown), then the method of multipliers runs on one
        factorization of ``B^T (A^T A + rho' M^T M) B + eps I`` (``rho'`` = ``rho`` times the mean
        diagonal of ``B^T A^T A B``; ``eps`` fixes the translation gauge). Feasible constraints
        converge in a few iterations (the penalty is large); inconsistent ones leave a residual
        that stops shrinking. ``M x - values`` then approximates the least-squares residual of the
        constraints, which is nonzero only on rows that take part in a conflict.

        The iterative solver meets the constraints exactly (by elimination) and returns the same
        map up to the CG tolerance; on inconsistent constraints it reports the least-squares
        residual of the fixed forms (the base constraints held exactly).

        Returns
        -------
        Solution
        """
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        if solver == "iterative":
            return self._solve_iterative(forms, values, tol=tol, probes=probes, seed=seed, start=start, check=check)
        B = self.basis
        if forms is None:
            M, d = self.C, self.d
        else:
            M = sp.vstack([self.C, forms]).tocsr()
            d = np.concatenate([self.d, np.asarray(values, dtype=float)])
        if self._reduced is None:
            H = (B.T @ (self.A.T @ self.A) @ B).tocsc()
            self._reduced = (H, float(H.diagonal().mean()), B.T @ (self.A.T @ self.b))
        H, scale, rhs0 = self._reduced
        Mr = (M @ B).tocsr()
        r = rho * scale
        H_eps = H + 1e-9 * scale * sp.identity(H.shape[0])
        K = (H_eps + r * (Mr.T @ Mr)).tocsc()
        lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        y, residual, it = _multipliers(lu, Mr, rhs0, d, r, tol, max_iterations, stall)
        def null_directions(k, seed, forms=None):
            z = np.random.default_rng(seed).standard_normal((H.shape[0], k))
            cols = [_multipliers(lu, Mr, H_eps @ z[:, j], np.zeros(len(d)), r, tol, max_iterations, stall)[0]
                    for j in range(k)]
            out = B @ np.stack(cols, axis=1)
            return out if forms is None else np.asarray(forms @ out)

        feasible = residual <= tol
        x = (B @ y).reshape(-1, 3)
        form_residual = None if forms is None else np.abs(forms @ x.reshape(-1) - d[self.C.shape[0]:])
        return Solution(x=x, residual=residual, iterations=it,
                        directions=null_directions(probes, seed) if probes and feasible else None,
                        null_directions=null_directions if feasible else None, form_residual=form_residual)

    def _solve_iterative(self, forms, values, *, tol, probes, seed, start, check):
        if self._iterative is None:
            self._iterative = map_solver.IterativeState.of(self, check=check)
        B = self.basis
        y_start = None
        if start is not None:
            y_start = (B.T @ np.asarray(start, float).reshape(-1)) / np.maximum(np.asarray(B.sum(axis=0)).ravel(), 1)
        y, extra, Z, free, iterations, _ = map_solver.solve_iterative(self, self._iterative, forms, values,
                                                                      start=y_start, check=check)
        x = (B @ y).reshape(-1, 3)
        flat = x.reshape(-1)
        residual = float(np.abs(self.C @ flat - self.d).max()) if self.C.shape[0] else 0.0
        form_residual = None
        if forms is not None:
            values = np.asarray(values, float)
            form_residual = np.abs(forms @ flat - values)
            if extra is not None and len(extra.inconsistent):
                form_residual = np.abs(least_squares_residual(sparse_product(forms @ B, self._iterative.base.Z),
                                                              values - forms @ B @ self._iterative.base.x0))
            residual = max(residual, float(form_residual.max()) if len(form_residual) else 0.0)
        feasible = residual <= tol

        def null_directions(k, seed, forms=None):
            z = np.random.default_rng(seed).standard_normal((Z.shape[1], k))
            # with forms, (forms B Z) z: never the (3N, k) directions themselves
            return B @ (Z @ z) if forms is None else np.asarray(((forms @ B) @ Z) @ z)

        return Solution(x=x, residual=residual, iterations=iterations,
                        directions=null_directions(probes, seed) if probes and feasible else None,
                        null_directions=null_directions if feasible else None, form_residual=form_residual)


@dataclass
class Solution:
    """x (N, 3); residual: ``max |M x - (d, values)|`` over all constraint rows; iterations (of the
    multipliers, or of CG); directions (3N, probes) random null-space directions of the
    constraints, or None; null_directions(k, seed, forms=None) -> (3N, k) more of them, or
    ``forms`` (p, 3N) applied to them, (p, k) (None unless the constraints were met); form_residual (k,) ``|forms x - values|`` of the fixed forms (on
    inconsistent ones: their least-squares residual), or None without forms."""

    x: np.ndarray
    residual: float
    iterations: int
    directions: np.ndarray = None
    null_directions: object = field(default=None, repr=False)
    form_residual: np.ndarray = None


def _multipliers(lu, M, rhs0, d, r, tol, max_iterations, stall):
    """Method of multipliers for ``min y^T K0 y / 2 - rhs0^T y`` s.t. ``M y = d``, where
    ``lu`` factors ``K0 + r M^T M``. Returns (y, residual, iterations)."""
    lam = np.zeros(M.shape[0])
    residual = np.inf
    history = []
    it = 0
    for it in range(1, max_iterations + 1):
        y = lu.solve(rhs0 + M.T @ (r * d - lam))
        res = M @ y - d
        residual = float(np.abs(res).max()) if len(res) else 0.0
        if residual <= tol:
            break
        history.append(residual)
        if len(history) > stall and residual > 0.5 * history[-1 - stall]:
            break
        lam = lam + r * res
    return y, residual, it


def build_problem(mesh, frames, cut, *, hex_size, singular_edges=None, tet_weights=None,
                  free_boundary_vertices=None, tangential_ends="auto", min_boundary_alignment=0.9,
                  solver="iterative", check=None):
    """Assemble the :class:`SeamlessProblem`.

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    frames : (m, 3, 3) combed tet frames
    cut : cut.Cut (reduced)
    hex_size : float, target hex edge length h
    singular_edges : optional (s, 4) int rows (tet, vertex lo, vertex hi, axis index of the
        holonomy in that tet's frame)
    tet_weights : optional (m,) positive weights multiplying each tet's volume in the energy
    free_boundary_vertices : optional (n,) bool; boundary faces touching these vertices get no
        plane constraint
    tangential_ends : "auto", "free" or "keep": the faces around free vertices where every
        singular edge ending there is on-axis and runs along the surface (its rotation axis more
        than 45 degrees from the face's held axis: a curve touching the boundary tangentially)
        are freed with the others ("free"), or keep their planes ("keep"), or ("auto") keep them
        when the continuous map with them has at most ``1.25 k + 2`` strictly flipped tets, k
        the count without them (two extra solves; see :data:`curve_ends.TANGENTIAL_FLIP_SLACK`)
    solver, check : for the two continuous solves of ``tangential_ends="auto"`` (as in
        :meth:`SeamlessProblem.solve`; ``check`` lets a cancel stop them between iterations)
    min_boundary_alignment : boundary faces whose normal is farther from every frame axis
        (``max |F^T n|`` below this, e.g. on creases the field is not aligned to) get no plane
        constraint: a plane across the field would fold the map

    The other boundary faces hold the coordinate :func:`crease_axes.boundary_axes` assigns them
    (the nearest axis, changed or freed where two faces of a sharp crease would hold the same).

    Returns
    -------
    SeamlessProblem
    """
    if tangential_ends not in ("auto", "free", "keep"):
        raise ValueError(f"tangential_ends must be 'auto', 'free' or 'keep', got {tangential_ends!r}")
    kept_bf = np.zeros(0, dtype=np.int64)
    if free_boundary_vertices is not None and tangential_ends != "free":
        bf = mesh.boundary_face_indices
        bf = bf[np.any(np.asarray(free_boundary_vertices, dtype=bool)[mesh.faces[bf]], axis=1)]
        kept_bf = bf[tangential_end_faces(mesh, frames, bf, singular_edges, free_boundary_vertices,
                                           min_boundary_alignment)]
    common = dict(hex_size=hex_size, singular_edges=singular_edges, tet_weights=tet_weights,
                  free_boundary_vertices=free_boundary_vertices, min_boundary_alignment=min_boundary_alignment,
                  solver=solver, check=check)
    if not len(kept_bf):
        return _assemble_axes(mesh, frames, cut, kept_bf=kept_bf, **common)
    if tangential_ends == "keep":
        kept = _assemble_axes(mesh, frames, cut, kept_bf=kept_bf, **common)
        kept.tangential_planes = {"faces": int(len(kept_bf)), "kept": True}
        return kept
    # auto: a tangential touch admits no integer-grid map either way (Liu and Bommes 2023); the
    # plane is kept where the map it gives is not folded more than the one without it
    freed = _assemble_axes(mesh, frames, cut, kept_bf=kept_bf[:0], **common)
    kept = _assemble_axes(mesh, frames, cut, kept_bf=kept_bf, **common)
    flips = [_flipped(p, hex_size, solver, check) for p in (freed, kept)]
    choice = kept if flips[1] <= TANGENTIAL_FLIP_SLACK * flips[0] + 2 else freed
    choice.tangential_planes = {"faces": int(len(kept_bf)), "kept": choice is kept,
                                "flipped_freed": flips[0], "flipped_kept": flips[1]}
    return choice


def _flipped(problem, hex_size, solver, check):
    """Tets the continuous map of ``problem`` strictly flips (``det(h J) < -FLIP_DET``)."""
    x = problem.solve(solver=solver, check=check).x
    return int(np.count_nonzero(np.linalg.det(hex_size * problem.jacobians(x)) < -FLIP_DET))


def _assemble_axes(mesh, frames, cut, *, solver, check, **assemble):
    """:func:`_assemble` with the boundary axes of the crease rule (:data:`crease_axes.MIN_CHANGED_ALIGNMENT`)
    or without it, whichever continuous map strictly flips fewer tets (ties: with it). The rule
    opens HexMe's transition prism (27 such tets with it, 4 661 without) but folds the paper's
    genus3 (5 274 with it, 569 without). Where both give the same axes (every other HexMe simple or
    nasty mesh and generated mesh), nothing more is assembled or solved."""
    ruled = _assemble(mesh, frames, cut, crease_alignment=MIN_CHANGED_ALIGNMENT, **assemble)
    if ruled.crease_rule is None:
        return ruled
    free = _assemble(mesh, frames, cut, crease_alignment=0.0, **assemble)
    flips = [_flipped(p, assemble["hex_size"], solver, check) for p in (ruled, free)]
    chosen = free if flips[1] < flips[0] else ruled
    chosen.crease_rule = {"faces": ruled.crease_rule["faces"], "kept": chosen is ruled,
                          "flipped_with": flips[0], "flipped_without": flips[1]}
    return chosen


def _assemble(mesh, frames, cut, *, hex_size, singular_edges, tet_weights, free_boundary_vertices,
              min_boundary_alignment, kept_bf, crease_alignment):
    """:func:`build_problem` with the boundary faces ``kept_bf`` (indices into ``mesh.faces``,
    touching free vertices) holding their nearest axis's plane after all."""
    tets, faces, face_tets = mesh.tets, mesh.faces, mesh.face_tets
    m = len(tets)
    glued = (face_tets[:, 1] >= 0) & ~cut.cut
    groups, n_groups = corner_groups(tets, faces, face_tets, glued)
    grads = barycentric_gradients(mesh)
    sq = np.sqrt(mesh.volumes if tet_weights is None else mesh.volumes * np.asarray(tet_weights, float))
    # energy: row 9t + 3i + j, d u_i / d p_j = sum_k x[g(t,k), i] grad_k[j]
    t_idx, i_idx, j_idx, k_idx = np.meshgrid(np.arange(m), np.arange(3), np.arange(3), np.arange(4), indexing="ij")
    rows = 9 * t_idx + 3 * i_idx + j_idx
    cols = 3 * groups[t_idx, k_idx] + i_idx
    vals = sq[t_idx] * grads[t_idx, k_idx, j_idx]
    A = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(9 * m, 3 * n_groups))
    b = (sq[:, None, None] * np.swapaxes(frames, 1, 2) / hex_size).reshape(-1)

    crow, ccol, cval = [], [], []
    frow, fcol, fval, fkind = [], [], [], []
    n_c = [0]
    n_f = [0]

    def add(rows_, cols_, vals_, store, counter, n_new):
        store[0].append(rows_ + counter[0])
        store[1].append(cols_)
        store[2].append(vals_)
        counter[0] += n_new

    # cut faces
    cf = np.flatnonzero(cut.cut)
    t0, t1 = face_tets[cf, 0], face_tets[cf, 1]
    ga = np.stack([groups[t0, _local_index(tets, t0, faces[cf, c])] for c in range(3)], axis=1)
    gb = np.stack([groups[t1, _local_index(tets, t1, faces[cf, c])] for c in range(3)], axis=1)
    R = GROUP[cut.matching[cf]]
    col, sign = _signed_permutation(R)  # (c, 3)
    nc = len(cf)
    for kk in (1, 2):
        for i in range(3):
            r_ = np.arange(nc)
            cols_ = np.stack([3 * gb[:, kk] + i, 3 * gb[:, 0] + i, 3 * ga[:, kk] + col[:, i], 3 * ga[:, 0] + col[:, i]], 1)
            vals_ = np.stack([np.ones(nc), -np.ones(nc), -sign[:, i], sign[:, i]], 1)
            add(np.repeat(r_, 4), cols_.ravel(), vals_.ravel(), (crow, ccol, cval), n_c, nc)
    for i in range(3):  # translation forms t_i = x[b0, i] - s x[a0, col_i]
        cols_ = np.stack([3 * gb[:, 0] + i, 3 * ga[:, 0] + col[:, i]], 1)
        vals_ = np.stack([np.ones(nc), -sign[:, i]], 1)
        add(np.repeat(np.arange(nc), 2), cols_.ravel(), vals_.ravel(), (frow, fcol, fval), n_f, nc)
        fkind.append(np.zeros(nc, dtype=np.int8))

    # singular edges: the two coordinates across the edge are integers at both ends
    if singular_edges is not None and len(singular_edges):
        se = np.asarray(singular_edges, dtype=np.int64)
        st, lo, hi, ax = se[:, 0], se[:, 1], se[:, 2], se[:, 3]
        for v in (lo, hi):
            g = groups[st, _local_index(tets, st, v)]
            for off in (1, 2):
                comp = (ax + off) % 3
                ns = len(se)
                add(np.arange(ns), 3 * g + comp, np.ones(ns), (frow, fcol, fval), n_f, ns)
                fkind.append(np.ones(ns, dtype=np.int8))

    # boundary faces: constant coordinate along the axis nearest the normal
    bf = mesh.boundary_face_indices
    if free_boundary_vertices is not None:
        bf = bf[~np.any(np.asarray(free_boundary_vertices)[faces[bf]], axis=1)]
    tb = face_tets[bf, 0]
    normals = mesh.boundary_face_normals[np.searchsorted(mesh.boundary_face_indices, bf)]
    alignment = np.abs(np.einsum("fji,fj->fi", frames[tb], normals))
    aligned = alignment.max(axis=1) >= min_boundary_alignment
    bf, tb, alignment = bf[aligned], tb[aligned], alignment[aligned]
    local = np.searchsorted(mesh.boundary_face_indices, bf)
    axis, free = boundary_axes(mesh, local, frames[tb], hex_size=hex_size, min_alignment=crease_alignment)
    changed = 0
    if crease_alignment > 0:  # the faces whose axis or freedom the rule changes
        axis0, free0 = boundary_axes(mesh, local, frames[tb], hex_size=hex_size, min_alignment=0.0)
        changed = int(np.count_nonzero((axis0 != axis) | (free0 != free)))
    bf, tb, axis = bf[~free], tb[~free], axis[~free]
    if len(kept_bf):  # the planes of faces around the ends of curves that touch the surface
        tk = face_tets[kept_bf, 0]
        nk = mesh.boundary_face_normals[np.searchsorted(mesh.boundary_face_indices, kept_bf)]
        bf, tb = np.concatenate([bf, kept_bf]), np.concatenate([tb, tk])
        axis = np.concatenate([axis, np.argmax(np.abs(np.einsum("fji,fj->fi", frames[tk], nk)), axis=1)])
    gv = np.stack([groups[tb, _local_index(tets, tb, faces[bf, c])] for c in range(3)], axis=1)
    nb = len(bf)
    for kk in (1, 2):
        cols_ = np.stack([3 * gv[:, kk] + axis, 3 * gv[:, 0] + axis], 1)
        vals_ = np.stack([np.ones(nb), -np.ones(nb)], 1)
        add(np.repeat(np.arange(nb), 2), cols_.ravel(), vals_.ravel(), (crow, ccol, cval), n_c, nb)
    add(np.arange(nb), 3 * gv[:, 0] + axis, np.ones(nb), (frow, fcol, fval), n_f, nb)
    fkind.append(np.full(nb, 2, dtype=np.int8))

    nvar = 3 * n_groups
    C = sp.csr_matrix((np.concatenate(cval), (np.concatenate(crow), np.concatenate(ccol))), shape=(n_c[0], nvar))
    C.sum_duplicates()
    C.eliminate_zeros()
    forms = sp.csr_matrix((np.concatenate(fval), (np.concatenate(frow), np.concatenate(fcol))), shape=(n_f[0], nvar))
    forms.sum_duplicates()
    forms.eliminate_zeros()
    C = C[np.diff(C.indptr) > 0]  # the rows that hold an entry
    d = np.zeros(C.shape[0])
    basis = identification_basis(C, d)
    # forms equal on every feasible x (e.g. a boundary patch's plane, repeated on each face) are
    # kept once; forms that vanish identically (t = x - x across a face whose sides share a group
    # or merged unknowns) are dropped
    reduced = (forms @ basis).tocsr()
    reduced.sum_duplicates()
    reduced.eliminate_zeros()
    keep_f = np.diff(reduced.indptr) > 0
    _, first = np.unique(_row_keys(reduced), axis=0, return_index=True)
    keep_f &= np.isin(np.arange(reduced.shape[0]), first)
    return SeamlessProblem(
        A=A, b=b, C=C, d=d, forms=forms[keep_f], form_kind=np.concatenate(fkind)[keep_f],
        groups=groups, n_groups=n_groups, grads=grads, cut_faces=cf,
        cut_groups=np.stack([ga, gb], axis=1), cut_rotation=R, basis=basis,
        crease_rule={"faces": changed} if changed else None,
    )


def _row_keys(M):
    """(rows, 2w) array identifying each row of a CSR matrix by its sorted (column, value) pairs,
    padded to the longest row's length w."""
    M = sp.csr_matrix(M)
    M.sort_indices()
    lengths = np.diff(M.indptr)
    w = int(lengths.max()) if len(lengths) else 0
    row = np.repeat(np.arange(M.shape[0]), lengths)
    pos = np.arange(M.nnz) - M.indptr[row]
    key = np.full((M.shape[0], 2 * w), -1.0)
    key[row, 2 * pos] = M.indices
    key[row, 2 * pos + 1] = M.data
    return key


def identification_basis(C, d):
    """(N, n) 0/1 basis ``B``: variables joined by constraint rows ``c (x_a - x_b) = 0`` share one
    unknown, so ``x = B y`` satisfies those rows for every y (boundary planes and glued cut-face
    equations are of this kind; they are most of the rows)."""
    C = sp.csr_matrix(C)
    n = C.shape[1]
    lengths = np.diff(C.indptr)
    two = np.flatnonzero((lengths == 2) & (np.asarray(d) == 0))
    at = C.indptr[two][:, None] + np.arange(2)
    vals = C.data[at]
    pairs = C.indices[at][vals[:, 0] == -vals[:, 1]]
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    return sp.csr_matrix((np.ones(n), (np.arange(n), labels)), shape=(n, labels.max() + 1 if n else 0))
