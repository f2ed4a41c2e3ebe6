"""The batch preview's geometry: the outline edges of a cube seen from a corner, the camera
framing and facing the slice, and a render whose pixels are mostly light body and field."""

import bpy
import numpy as np
import pytest

from framefield_addon.blender import preview

CUBE_QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
CUBE_POINTS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                        [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float) - 0.5


def _cube_edges():
    loops = CUBE_QUADS.ravel()
    pairs = np.stack([CUBE_QUADS, np.roll(CUBE_QUADS, -1, axis=1)], -1).reshape(-1, 2)
    edges, loop_edges = np.unique(np.sort(pairs, axis=1), axis=0, return_inverse=True)
    loop_faces = np.repeat(np.arange(6), 4)
    del loops
    return edges, loop_edges.reshape(-1), loop_faces


def test_cube_from_a_corner_has_a_hexagonal_silhouette_and_three_visible_creases():
    edges, loop_edges, loop_faces = _cube_edges()
    edge_faces, many = preview.edge_faces_of(len(edges), loop_edges, loop_faces)
    assert len(edges) == 12 and np.all(edge_faces >= 0) and not many.any()
    p = CUBE_POINTS[CUBE_QUADS]
    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    eye = np.array([5.0, 4.0, 3.0])
    silhouette, crease = preview.outline_edges(edge_faces, normals, p.mean(axis=1), eye)
    assert len(silhouette) == 6 and len(crease) == 3
    corner = 6  # (0.5, 0.5, 0.5): the corner facing the eye, where the three visible creases meet
    assert all(corner in edges[e] for e in crease)
    # an open box (top removed): its four top edges are boundary, drawn dark
    keep = np.flatnonzero(np.arange(6) != 1)
    remap = -np.ones(6, dtype=int)
    remap[keep] = np.arange(5)
    mask = loop_faces != 1
    edge_faces, _ = preview.edge_faces_of(len(edges), loop_edges[mask], remap[loop_faces[mask]])
    silhouette, _ = preview.outline_edges(edge_faces, normals[keep], p.mean(axis=1)[keep], eye)
    top = {tuple(sorted(e)) for e in CUBE_QUADS[1, [[0, 1], [1, 2], [2, 3], [3, 0]]]}
    assert top <= {tuple(edges[e]) for e in silhouette}


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_camera_faces_the_slice_and_frames_every_point(axis):
    from mathutils import Vector

    back = preview.view_direction(axis)
    assert np.argmax(np.abs(back)) == axis  # the slice axis is the one most normal to the view
    rotation = np.array(Vector(tuple(back)).to_track_quat('Z', 'Y').to_matrix())
    points = np.random.default_rng(axis).random((500, 3)) * [3.0, 1.0, 0.5]
    fov, aspect = 0.4, 4 / 3
    eye = preview.frame_camera(rotation, points, fov, aspect)
    rel = (points - eye) @ rotation  # camera coordinates: -z forward
    depth = -rel[:, 2]
    assert np.all(depth > 0)
    x, y = rel[:, 0] / depth, rel[:, 1] / depth
    tx = np.tan(fov / 2)
    assert np.all(np.abs(x) <= tx) and np.all(np.abs(y) <= tx / aspect)
    assert max(np.abs(x).max() / tx, np.abs(y).max() / (tx / aspect)) > 0.9  # fills the frame


def test_preview_of_the_prism_is_light_with_field_colour(prism, tmp_path):
    from framefield_addon.compute import Settings, compute_field
    from framefield_addon.blender import results

    compute_field(bpy.context, prism, Settings(tet_size=0.12, max_iterations=30))
    field = results.field_object(prism)
    results.set_display(field, results.default_display(field, pixels=120))
    target = tmp_path / "prism.png"
    preview.render_preview(bpy, prism, str(target), "WORKBENCH", (160, 120), transparent=True)
    image = bpy.data.images.load(str(target))
    px = np.empty(160 * 120 * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    rgba = px.reshape(120, 160, 4)
    import sys
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[2] / "scripts"))
    from preview_pixels import classify
    obj, field_px, dark = classify(rgba)
    assert obj.sum() > 2000
    assert dark.sum() / obj.sum() < 0.15 and field_px.sum() / obj.sum() > 0.15
    # nothing of the preview is left in the file
    assert not [o for o in bpy.data.objects if o.name.startswith("FrameField Preview")]
    assert not [m for m in bpy.data.materials if m.name.startswith("FrameField Preview")]
