"""The batch preview render: a camera facing the glyph slice and framing the object, a light
ghost of its surface with a thin dark outline of its silhouette and faint sharp edges, a PNG.

The conventions are those of the frame-field figures of the literature: a light silhouette,
the field on a slice facing the viewer, singular curves thin against the body. The outline
is computed for the camera (dark: edges between a front- and a back-facing face and open
boundary edges; faint: visible edges sharper than SHARP_ANGLE), never every edge of a dense scan.
"""

import os

import numpy as np

from ..solver_lib.core.atomic_files import atomic_path

#: camera direction (from the object towards the camera) for each slice axis: mostly along the
#: axis so the slice faces the viewer, tilted enough to show the object in depth
VIEW_DIRECTIONS = {0: (0.82, -0.42, 0.38), 1: (0.42, -0.82, 0.38), 2: (0.32, -0.55, 0.77)}
SHARP_ANGLE = 40.0  # degrees between face normals
OUTLINE_PIXELS = 1.3  # line width
GHOST_COLOR = (0.88, 0.90, 0.93, 0.14)
OUTLINE_COLOR = (0.22, 0.24, 0.28, 1.0)  # silhouette and boundary: dark
CREASE_COLOR = (0.50, 0.52, 0.56, 1.0)  # sharp edges inside the silhouette: faint
#: a soft studio light: the bars keep their shading, their shadowed sides stay coloured
STUDIO_LIGHT = "outdoor.sl"
ENGINES = ("WORKBENCH", "EEVEE", "CYCLES")


def view_direction(axis):
    """Unit vector from the object towards the camera for slice axis index 0, 1, 2."""
    direction = np.asarray(VIEW_DIRECTIONS[int(axis)], dtype=np.float64)
    return direction / np.linalg.norm(direction)


def frame_camera(rotation, points, fov, aspect, margin=1.06):
    """Camera location, with rotation (3, 3) (columns: right, up, back), framing points (n, 3).

    fov: the angle of the larger image side (sensor fit AUTO); aspect: width / height.
    """
    right, up, back = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    pts = np.asarray(points, dtype=np.float64)
    x, y = pts @ right, pts @ up
    centre = pts.mean(axis=0)
    centre = centre + right * (0.5 * (x.max() + x.min()) - centre @ right) \
        + up * (0.5 * (y.max() + y.min()) - centre @ up)
    rel = pts - centre
    x, y, z = rel @ right, rel @ up, rel @ back
    half = fov / 2
    tx, ty = (np.tan(half), np.tan(half) / aspect) if aspect >= 1 else (np.tan(half) * aspect, np.tan(half))
    distance = max(np.max(np.abs(x) / tx + z), np.max(np.abs(y) / ty + z)) * margin
    return centre + back * distance


def outline_edges(edge_faces, normals, centres, eye, *, nonmanifold=None, sharp_angle=SHARP_ANGLE):
    """The edges drawn from ``eye`` (3,): (silhouette and boundary edges, crease edges).

    Silhouette: between a front- and a back-facing face; boundary: of one face (open surfaces);
    crease: sharper than ``sharp_angle`` with a front-facing face, or non-manifold, and not on
    the silhouette. edge_faces (e, 2) the two faces of each edge (-1: none); normals and
    centres (f, 3) of the faces, in world space; nonmanifold (e,) bool: edges of more than two
    faces. Returns two index arrays into the edges.
    """
    normals = np.asarray(normals, dtype=np.float64)
    facing = np.einsum("ij,ij->i", normals, eye - np.asarray(centres, dtype=np.float64)) > 0
    a, b = edge_faces[:, 0], edge_faces[:, 1]
    boundary = (a < 0) | (b < 0)
    fa, fb = facing[np.maximum(a, 0)], facing[np.maximum(b, 0)]
    silhouette = boundary | (fa != fb)
    cosine = np.einsum("ij,ij->i", normals[np.maximum(a, 0)], normals[np.maximum(b, 0)])
    crease = ~boundary & (cosine < np.cos(np.radians(sharp_angle))) & (fa | fb)
    if nonmanifold is not None:
        crease |= nonmanifold
    return np.flatnonzero(silhouette), np.flatnonzero(crease & ~silhouette)


def edge_faces_of(edge_count, loop_edges, loop_faces):
    """Faces of each edge from the loops' edge and face indices (l,) -> ((e, 2) with -1 where an
    edge has fewer than two faces, (e,) bool: edges of more than two faces)."""
    order = np.argsort(loop_edges, kind="stable")
    faces_sorted = loop_faces[order]
    count = np.bincount(loop_edges, minlength=edge_count)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    out = np.full((edge_count, 2), -1, dtype=np.int64)
    has = count >= 1
    out[has, 0] = faces_sorted[first[has]]
    two = count >= 2
    out[two, 1] = faces_sorted[first[two] + 1]
    return out, count > 2


def ribbons(vertices, edges, eye, pixel_at_unit_distance, width_pixels=OUTLINE_PIXELS):
    """Camera-facing quads (4 per edge) of width ``width_pixels``. -> (points (4e, 3), quads (e, 4))"""
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    d = d / np.maximum(length, 1e-30)
    to_eye = eye - 0.5 * (a + b)
    distance = np.linalg.norm(to_eye, axis=1, keepdims=True)
    side = np.cross(d, to_eye)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-30)
    half = 0.5 * width_pixels * pixel_at_unit_distance * distance
    side *= half
    a, b = a - d * half, b + d * half  # overlap at the joints
    points = np.stack([a - side, b - side, b + side, a + side], axis=1).reshape(-1, 3)
    quads = np.arange(4 * len(edges)).reshape(-1, 4)
    return points, quads


def _mesh_arrays(mesh, matrix):
    """World-space vertices, edges, edge faces, face normals and centres of a bpy mesh."""
    n, e, f, loops = len(mesh.vertices), len(mesh.edges), len(mesh.polygons), len(mesh.loops)
    co = np.empty(3 * n, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    edges = np.empty(2 * e, dtype=np.int32)
    mesh.edges.foreach_get("vertices", edges)
    normals, centres = np.empty(3 * f, dtype=np.float32), np.empty(3 * f, dtype=np.float32)
    mesh.polygons.foreach_get("normal", normals)
    mesh.polygons.foreach_get("center", centres)
    totals = np.empty(f, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    loop_edges = np.empty(loops, dtype=np.int32)
    mesh.loops.foreach_get("edge_index", loop_edges)
    linear, offset = matrix[:3, :3], matrix[:3, 3]
    normal_matrix = np.linalg.inv(linear).T
    world_normals = normals.reshape(-1, 3) @ normal_matrix.T
    world_normals /= np.maximum(np.linalg.norm(world_normals, axis=1, keepdims=True), 1e-30)
    loop_faces = np.repeat(np.arange(f), totals)
    edge_faces, many = edge_faces_of(e, loop_edges.astype(np.int64), loop_faces)
    return (co.reshape(-1, 3) @ linear.T + offset, edges.reshape(-1, 2).astype(np.int64), edge_faces, many,
            world_normals, centres.reshape(-1, 3) @ linear.T + offset)


def _slice_axis(bpy, obj):
    from . import results
    field = results.field_object(obj)
    if field is None or results.display_modifier(field) is None:
        return 2
    return "XYZ".index(results.display_settings(field)["Slice Axis"])


def _material(bpy, name, color):
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = color
    if color[3] < 1:
        mat.surface_render_method = 'BLENDED'
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = color[:3] + (1.0,)
        bsdf.inputs["Alpha"].default_value = color[3]
    return mat


def _setup_engine(scene, engine, transparent):
    scene.render.film_transparent = transparent
    if engine == "CYCLES":
        scene.render.engine = 'CYCLES'
        scene.cycles.device = 'CPU'
        scene.cycles.samples = 32
        scene.cycles.use_denoising = False
    elif engine == "EEVEE":
        scene.render.engine = 'BLENDER_EEVEE' if 'BLENDER_EEVEE' in _engines(scene) else 'BLENDER_EEVEE_NEXT'
        scene.eevee.taa_render_samples = 16
    else:
        scene.render.engine = 'BLENDER_WORKBENCH'
        shading = scene.display.shading
        shading.light = 'STUDIO'
        shading.color_type = 'MATERIAL'
        shading.show_object_outline = False
        shading.show_cavity = False
        shading.show_shadows = False
        shading.studio_light = STUDIO_LIGHT
        scene.display.render_aa = '8'
    scene.view_settings.view_transform = 'Standard'


def _engines(scene):
    return {item.identifier for item in scene.render.bl_rna.properties["engine"].enum_items}


def render_preview(bpy, obj, path, engine, resolution, *, transparent=False):
    """Render obj's result from a camera facing its glyph slice over a ghost of obj; write a PNG.

    The source itself is only hidden from the render while rendering; the helper objects
    (camera, light, ghost, outline) and their data are removed afterwards. transparent: no
    background (RGBA PNG; the object's pixels are those with alpha > 0).
    """
    from mathutils import Matrix, Vector

    if engine not in ENGINES:
        raise ValueError(f"unknown render engine {engine!r} (use one of {', '.join(ENGINES)})")
    scene = bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    matrix = np.array(obj.matrix_world)
    vertices, edges, edge_faces, many, normals, centres = _mesh_arrays(evaluated.data, matrix)
    if len(vertices) == 0:
        vertices = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
    helpers, datablocks, materials = [], [], []

    def link(name, data):
        helper = bpy.data.objects.new(name, data)
        scene.collection.objects.link(helper)
        helpers.append(helper)
        datablocks.append(data)
        return helper

    back = view_direction(_slice_axis(bpy, obj))
    rotation = np.array(Vector(tuple(back)).to_track_quat('Z', 'Y').to_matrix())
    cam_data = bpy.data.cameras.new("FrameField Preview Camera")
    cam_data.lens = 85
    camera = link("FrameField Preview Camera", cam_data)
    scene.camera = camera
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    eye = frame_camera(rotation, vertices, cam_data.angle, resolution[0] / resolution[1])
    camera.matrix_world = Matrix.Translation(Vector(tuple(eye))) @ Matrix(rotation.tolist()).to_4x4()
    pixel = 2 * np.tan(cam_data.angle / 2) / max(resolution)  # pixel size at unit distance

    ghost_mat = _material(bpy, "FrameField Preview Ghost", GHOST_COLOR)
    outline_mats = [_material(bpy, "FrameField Preview Outline", OUTLINE_COLOR),
                    _material(bpy, "FrameField Preview Crease", CREASE_COLOR)]
    materials += [ghost_mat] + outline_mats
    ghost_mesh = bpy.data.meshes.new_from_object(evaluated)
    ghost_mesh.materials.clear()
    ghost_mesh.materials.append(ghost_mat)
    ghost = link("FrameField Preview Ghost", ghost_mesh)
    ghost.matrix_world = obj.matrix_world

    groups = outline_edges(edge_faces, normals, centres, eye, nonmanifold=many) if len(edges) else ()
    for drawn, mat in zip(groups, outline_mats):
        outline_mesh = bpy.data.meshes.new(mat.name)
        if len(drawn):
            points, quads = ribbons(vertices, edges[drawn], eye, pixel)
            outline_mesh.from_pydata(points.tolist(), [], quads.tolist())
        outline_mesh.materials.append(mat)
        link(mat.name, outline_mesh)
    if engine != "WORKBENCH":
        light_data = bpy.data.lights.new("FrameField Preview Light", 'SUN')
        light_data.energy = 4.0
        light = link("FrameField Preview Light", light_data)
        light.rotation_euler = (0.6, 0.2, 0.8)

    was_hidden = obj.hide_render
    obj.hide_render = True
    scene.render.image_settings.file_format = 'PNG'
    scene.render.image_settings.color_mode = 'RGBA' if transparent else 'RGB'
    world = scene.world or bpy.data.worlds.new("FrameField Preview World")
    scene.world = world
    world.color = (1.0, 1.0, 1.0)
    background = next((n for n in world.node_tree.nodes if n.type == 'BACKGROUND'), None) \
        if getattr(world, "node_tree", None) is not None else None
    old_background = tuple(background.inputs["Color"].default_value) if background is not None else None
    if background is not None:  # Cycles and Eevee light the scene with the world's nodes
        background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    _setup_engine(scene, engine, transparent)
    try:
        with atomic_path(os.path.abspath(path)) as tmp:
            scene.render.filepath = tmp
            bpy.ops.render.render(write_still=True)
    finally:
        obj.hide_render = was_hidden
        if background is not None:
            background.inputs["Color"].default_value = old_background
        for helper in helpers:
            bpy.data.objects.remove(helper)
        for data in datablocks:
            for collection in (bpy.data.meshes, bpy.data.cameras, bpy.data.lights):
                if data in collection.values():
                    collection.remove(data)
        for mat in materials:
            bpy.data.materials.remove(mat)
    return path
