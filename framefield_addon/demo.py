"""Built-in demo model: a triangular prism, whose octahedral field has one singular curve
(valence 3) along the prism axis."""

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


def add_triangular_prism(context, name="Prism", side=1.0, length=1.5):
    """Link a new prism mesh object to the scene collection, make it active; returns it."""
    vertices, faces = triangular_prism_geometry(side, length)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    context.scene.collection.objects.link(obj)
    context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj
