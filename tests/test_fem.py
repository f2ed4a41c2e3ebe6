from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from solver_lib.mesh import fem
from solver_lib.mesh.io import read_medit
from solver_lib.mesh.tetmesh import TetMesh, box_mesh

SPHERE = Path(__file__).parent / "data" / "arff" / "sphere_r0.17.mesh"
# First nonzero Neumann eigenvalue of -Laplace on the unit ball: (first root of j_1')^2.
BALL_NEUMANN_LAMBDA1 = 2.0815759778181**2


@pytest.fixture(scope="module")
def sphere():
    return TetMesh.from_arrays(*read_medit(SPHERE))


@pytest.fixture(scope="module")
def jittered_box():
    """A 2x2x2 Kuhn box with interior vertex moved so its tets are generic (no right angles)."""
    base = box_mesh(2)
    rng = np.random.default_rng(3)
    v = base.vertices + 0.15 * rng.standard_normal(base.vertices.shape) * ~base.boundary_vertices[:, None]
    return TetMesh.from_arrays(v, base.tets)


@pytest.fixture(scope="module", params=["sphere", "jittered_box", "box"])
def mesh(request, sphere, jittered_box):
    return {"sphere": sphere, "jittered_box": jittered_box, "box": box_mesh(3)}[request.param]


def reference_stiffness(mesh):
    """Slow per-tet loop: gradients from the inverse Jacobian, K = V G G^T."""
    n = mesh.n_vertices
    L = np.zeros((n, n))
    for tet in mesh.tets:
        p = mesh.vertices[tet]
        J = (p[1:] - p[0]).T  # columns = edge vectors
        grads = np.zeros((4, 3))
        grads[1:] = np.linalg.inv(J)  # row i: gradient of barycentric coordinate i
        grads[0] = -grads[1:].sum(0)
        vol = abs(np.linalg.det(J)) / 6
        L[np.ix_(tet, tet)] += vol * grads @ grads.T
    return L


def test_stiffness_matches_reference_loop(jittered_box):
    L = fem.stiffness_matrix(jittered_box).toarray()
    np.testing.assert_allclose(L, reference_stiffness(jittered_box), atol=1e-12)


def test_stiffness_kernel_symmetry_psd(mesh):
    L = fem.stiffness_matrix(mesh)
    assert L.format == "csr" and L.shape == (mesh.n_vertices,) * 2
    scale = abs(L).max()
    assert np.abs(L @ np.ones(mesh.n_vertices)).max() <= 1e-13 * scale
    assert (L - L.T).count_nonzero() == 0
    w = np.linalg.eigvalsh(L.toarray())
    assert w.min() >= -1e-12 * scale
    assert np.count_nonzero(w < 1e-10 * scale) == 1  # connected: only constants in the kernel


def test_linear_functions_energy_exact(mesh):
    L = fem.stiffness_matrix(mesh)
    rng = np.random.default_rng(0)
    a = rng.standard_normal(3)
    q = mesh.vertices @ a + 2.5
    assert fem.dirichlet_energy(L, q) == pytest.approx(0.5 * a @ a * mesh.total_volume, rel=1e-12)
    A = rng.standard_normal((3, 4))
    Q = mesh.vertices @ A
    assert fem.dirichlet_energy(L, Q) == pytest.approx(0.5 * np.sum(A**2) * mesh.total_volume, rel=1e-12)


def test_mass_matrix_integrates_exactly():
    mesh = box_mesh(2, upper=(2.0, 1.0, 1.0))
    M = fem.mass_matrix(mesh)
    x, y = mesh.vertices[:, 0], mesh.vertices[:, 1]
    one = np.ones(mesh.n_vertices)
    assert one @ M @ one == pytest.approx(2.0, rel=1e-14)
    # P1 interpolates linear functions exactly, so products integrate exactly.
    assert x @ M @ x == pytest.approx(8 / 3, rel=1e-12)  # int_0^2 x^2 dx
    assert x @ M @ y == pytest.approx(1.0, rel=1e-12)  # int x dx * int y dy = 2 * 1/2
    Ml = fem.mass_matrix(mesh, lumped=True)
    assert Ml.format == "csr" and Ml.count_nonzero() == mesh.n_vertices
    np.testing.assert_allclose(Ml.diagonal(), np.asarray(M.sum(axis=1)).ravel(), rtol=1e-13)


def test_mass_matrix_local_pattern(sphere):
    single = TetMesh.from_arrays(sphere.vertices[sphere.tets[0]], [[0, 1, 2, 3]])
    M = fem.mass_matrix(single).toarray()
    V = single.volumes[0]
    np.testing.assert_allclose(M, V / 20 * (np.ones((4, 4)) + np.eye(4)), rtol=1e-14)
    Mfull = fem.mass_matrix(sphere)
    assert np.ones(sphere.n_vertices) @ Mfull @ np.ones(sphere.n_vertices) == pytest.approx(sphere.total_volume, rel=1e-13)
    assert (Mfull - Mfull.T).count_nonzero() == 0
    assert np.linalg.eigvalsh(Mfull.toarray()).min() > 0


def test_graph_laplacian(sphere):
    G = fem.graph_laplacian(sphere)
    assert np.all(G @ np.ones(sphere.n_vertices) == 0)
    degree = np.bincount(sphere.edges.ravel(), minlength=sphere.n_vertices)
    np.testing.assert_array_equal(G.diagonal(), degree)
    e = sphere.edges
    np.testing.assert_array_equal(np.asarray(G[e[:, 0], e[:, 1]]).ravel(), -1.0)
    assert G.nnz == sphere.n_vertices + 2 * len(e)


def test_energy_density_is_nonnegative_and_integrates_to_the_energy(sphere):
    L = fem.stiffness_matrix(sphere)
    rng = np.random.default_rng(1)
    q = rng.standard_normal((sphere.n_vertices, 9))
    energy = fem.dirichlet_energy(L, q)
    per_vertex = fem.energy_density(sphere, q, per_volume=False)
    assert per_vertex.shape == (sphere.n_vertices,)
    assert per_vertex.sum() == pytest.approx(energy, rel=1e-12)
    density = fem.energy_density(sphere, q)
    assert density.min() >= 0.0
    # the edge split of the energy (w_ij = -L_ij) goes negative at obtuse dihedral angles; this does not
    vertex_volumes = np.asarray(fem.mass_matrix(sphere).sum(axis=1)).ravel()
    assert density @ vertex_volumes == pytest.approx(energy, rel=1e-12)
    np.testing.assert_allclose(fem.energy_density(sphere, q + 3.0), density, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fem.energy_density(sphere, 2.0 * q), 4.0 * density, rtol=1e-12)
    # a linear field has the constant density 0.5 |a|^2 at every vertex
    a = np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(fem.energy_density(sphere, sphere.vertices @ a), 2.5, rtol=1e-10)
    # a field that only varies near one vertex puts no energy on vertices away from its tets
    spike = np.zeros(sphere.n_vertices)
    spike[0] = 1.0
    near = np.unique(sphere.tets[np.any(sphere.tets == 0, axis=1)])
    far = np.setdiff1d(np.arange(sphere.n_vertices), near)
    d = fem.energy_density(sphere, spike)
    assert np.all(d[far] == 0) and np.all(d[near] > 0)


def test_energy_input_checked(sphere):
    L = fem.stiffness_matrix(sphere)
    with pytest.raises(ValueError, match="shape"):
        fem.dirichlet_energy(L, np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        fem.energy_density(sphere, np.full(sphere.n_vertices, np.nan))
    with pytest.raises(ValueError, match="shape"):
        fem.energy_density(sphere, np.zeros(5))


def test_smallest_eigenvalue_ball(sphere):
    L, M = fem.stiffness_matrix(sphere), fem.mass_matrix(sphere)
    lam = fem.smallest_nonzero_eigenvalue(L, M)  # n = 790: sparse shift-invert path
    dense = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)
    assert lam == pytest.approx(dense[1], rel=1e-9)
    assert lam == pytest.approx(BALL_NEUMANN_LAMBDA1, rel=0.03)  # coarse mesh, P1 overestimates
    assert lam > BALL_NEUMANN_LAMBDA1


def test_smallest_eigenvalue_two_components(sphere):
    two = TetMesh.from_arrays(
        np.vstack([sphere.vertices, sphere.vertices + [5.0, 0, 0]]), np.vstack([sphere.tets, sphere.tets + sphere.n_vertices])
    )
    L, M = fem.stiffness_matrix(two), fem.mass_matrix(two)
    single = fem.smallest_nonzero_eigenvalue(fem.stiffness_matrix(sphere), fem.mass_matrix(sphere))
    assert fem.smallest_nonzero_eigenvalue(L, M) == pytest.approx(single, rel=1e-8)
    small = box_mesh(2)
    two_small = TetMesh.from_arrays(
        np.vstack([small.vertices, small.vertices * 2 + 5]), np.vstack([small.tets, small.tets + small.n_vertices])
    )
    # Dense path; the larger copy (twice the size) has a quarter of the eigenvalue.
    lam_small = fem.smallest_nonzero_eigenvalue(fem.stiffness_matrix(small), fem.mass_matrix(small))
    lam_two = fem.smallest_nonzero_eigenvalue(fem.stiffness_matrix(two_small), fem.mass_matrix(two_small))
    assert lam_two == pytest.approx(lam_small / 4, rel=1e-10)


def test_smallest_eigenvalue_cube_converges():
    # Neumann unit cube: lambda_1 = pi^2; P1 errors shrink with refinement.
    errors = []
    for k in (2, 4):
        mesh = box_mesh(k)
        lam = fem.smallest_nonzero_eigenvalue(fem.stiffness_matrix(mesh), fem.mass_matrix(mesh))
        errors.append(lam / np.pi**2 - 1)
    assert 0 < errors[1] < errors[0] / 3
