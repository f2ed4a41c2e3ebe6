"""The diagnosis's reading of a rounded map (solver_lib.hexmesh.diagnosis)."""

from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

from solver_lib.hexmesh.diagnosis import unrounded_singular_forms
from solver_lib.hexmesh.parametrization import FORM_KINDS
from solver_lib.mesh.tetmesh import box_mesh


def _problem(mesh):
    # one unknown group per tet corner; a singular form on each of two groups' v coordinate and a
    # translation form on a third
    groups = np.arange(4 * mesh.n_tets).reshape(-1, 4)
    n = 3 * groups.size
    cols = [3 * groups[0, 0] + 1, 3 * groups[5, 2] + 1, 3 * groups[7, 1]]
    forms = sp.csr_matrix((np.ones(3), (np.arange(3), cols)), shape=(3, n))
    kind = np.array([FORM_KINDS.index("singular"), FORM_KINDS.index("singular"), FORM_KINDS.index("translation")])
    return SimpleNamespace(forms=forms, form_kind=kind, groups=groups), cols


def test_singular_coordinates_off_the_integers_are_counted_and_located():
    mesh = box_mesh(2)
    problem, cols = _problem(mesh)
    x = np.zeros((problem.groups.size, 3))
    assert unrounded_singular_forms(mesh, problem, x) == (0, None, 0.0)
    x.reshape(-1)[cols[2]] = 0.5  # a translation off the integers is not a singular curve's
    assert unrounded_singular_forms(mesh, problem, x)[0] == 0
    x.reshape(-1)[cols[1]] = 2.5
    count, where, frac = unrounded_singular_forms(mesh, problem, x)
    assert count == 1 and np.isclose(frac, 0.5)
    assert np.allclose(where, mesh.vertices[mesh.tets[5, 2]])
