"""Fixtures shared by the solver tests: the bundled small ball (790 vertices) and its problems."""

from pathlib import Path

import pytest

from solver_lib.optimize.problem import FieldProblem
from solver_lib.mesh.io import load_mesh

SPHERE = Path(__file__).parent / "data" / "arff" / "sphere_r0.17.mesh"


@pytest.fixture(scope="session")
def mesh():
    """The paper's coarsest ball mesh, sphere_r0.17.mesh."""
    return load_mesh(SPHERE)


@pytest.fixture(scope="session")
def problems(mesh):
    """Octahedral and odeco FieldProblems on :func:`mesh`, by variety name."""
    return {v: FieldProblem(mesh, v) for v in ("octahedral", "odeco")}
