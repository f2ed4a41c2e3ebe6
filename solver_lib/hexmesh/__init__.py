"""Hex meshes from frame fields: integer-grid map (CubeCover) and hex extraction (HexEx-style).

Modules, in pipeline order: :mod:`tet_frames` (per-tet frames, matchings, edge holonomy),
:mod:`cut` (combing along a dual spanning tree, reduced cut), :mod:`parametrization` (seamless
map as constrained least squares), :mod:`rounding` (greedy integer rounding), :mod:`extract`
(hex cells), :mod:`untangle` (moving hex vertices out of inverted hexes), :mod:`quality`
(scaled Jacobian); :mod:`mesher` runs them in order.
"""

from .mesher import HexMeshResult, default_hex_size, hex_mesh

__all__ = ["HexMeshResult", "default_hex_size", "hex_mesh"]
