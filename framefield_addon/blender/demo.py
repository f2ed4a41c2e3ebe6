"""Built-in demo models: a triangular prism, whose octahedral field has one singular curve
(valence 3) along the prism axis, and a triangular plus a pentagonal prism in one object (a
pentagon's field turns the other way around its centre: one valence-5 curve along its axis)."""

import math

import bpy


def triangular_prism_geometry(side=1.0, length=1.5):
    """(vertices list of 6 xyz, faces list) of an equilateral prism along Z, centred at 0."""
    radius = side / math.sqrt(3.0)
    ring = [(radius * math.cos(a), radius * math.sin(a))
            for a in (math.pi / 2, math.pi / 2 + 2 * math.pi / 3, math.pi / 2 + 4 * math.pi / 3)]
    h = length / 2.0
    vertices = [(x, y, -h) for x, y in ring] + [(x, y, h) for x, y in ring]
    faces = [(2, 1, 0), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5)]
    return vertices, faces


def regular_prism_geometry(sides, radius=0.6, length=1.5, centre=(0.0, 0.0)):
    """(vertices, faces) of a prism along Z over a regular polygon with ``sides`` corners."""
    ring = [(centre[0] + radius * math.cos(math.pi / 2 + 2 * math.pi * k / sides),
             centre[1] + radius * math.sin(math.pi / 2 + 2 * math.pi * k / sides)) for k in range(sides)]
    h = length / 2.0
    vertices = [(x, y, -h) for x, y in ring] + [(x, y, h) for x, y in ring]
    faces = [tuple(reversed(range(sides))), tuple(range(sides, 2 * sides))]
    faces += [(k, (k + 1) % sides, sides + (k + 1) % sides, sides + k) for k in range(sides)]
    return vertices, faces


def _link_new_object(context, name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    context.scene.collection.objects.link(obj)
    context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def add_triangular_prism(context, name="Prism", side=1.0, length=1.5):
    """Link a new prism mesh object to the scene collection, make it active; returns it."""
    vertices, faces = triangular_prism_geometry(side, length)
    return _link_new_object(context, name, vertices, faces)


def add_prism_pair(context, name="Prisms", length=1.5):
    """One object with a triangular and a pentagonal prism side by side (two shells)."""
    tri_v, tri_f = regular_prism_geometry(3, 0.62, length, centre=(-0.75, 0.0))
    pen_v, pen_f = regular_prism_geometry(5, 0.62, length, centre=(0.75, 0.0))
    offset = len(tri_v)
    faces = tri_f + [tuple(i + offset for i in f) for f in pen_f]
    return _link_new_object(context, name, tri_v + pen_v, faces)
