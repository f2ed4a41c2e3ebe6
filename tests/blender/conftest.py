"""bpy fixtures for the add-on tests: factory settings per test, add-on registered."""

import os
import sys

import pytest

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

bpy = pytest.importorskip("bpy")

import framefield_addon  # noqa: E402


@pytest.fixture
def blender():
    """Empty factory scene with the add-on registered; unregistered afterwards."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    framefield_addon.register()
    yield bpy.context
    from framefield_addon import results
    for coll in list(bpy.data.collections):  # also deletes the cached field files
        if "framefield_source" in coll:
            results.clear_results(coll["framefield_source"])
    if hasattr(bpy.types.Scene, "framefield"):
        framefield_addon.unregister()


@pytest.fixture
def fast_settings():
    """Coarse, quick solver settings."""
    from framefield_addon.compute import Settings
    return Settings(edge_length_fac=0.25, max_iterations=15)


@pytest.fixture
def cube(blender):
    """Active 2x2x2 cube mesh object, rotated and moved so world space differs from local."""
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0.5, -0.25, 1.0), rotation=(0.3, 0.2, 0.1))
    return blender.active_object


@pytest.fixture
def prism(blender):
    from framefield_addon.demo import add_triangular_prism
    return add_triangular_prism(blender)


def glyph_instances(glyph_obj):
    """(translations (k,3), 3x3 parts (k,3,3)) of the evaluated glyph instances of glyph_obj."""
    import numpy as np
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mats = [np.array(inst.matrix_world) for inst in depsgraph.object_instances
            if inst.is_instance and inst.parent is not None and inst.parent.original == glyph_obj]
    mats = np.array(mats).reshape(-1, 4, 4)
    return mats[:, :3, 3], mats[:, :3, :3]
