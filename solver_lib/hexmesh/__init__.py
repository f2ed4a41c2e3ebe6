"""Hex meshes from frame fields: integer-grid map (CubeCover) and hex extraction (HexEx-style).

:mod:`mesher` runs the stages in order; docs/hexmesh.md's stage table names each stage's modules:
frames (:mod:`tet_frames`, :mod:`straighten`), cut (:mod:`cut`, :mod:`align`), parametrization
(:mod:`parametrization`, :mod:`curve_ends`, :mod:`crease_axes`, :mod:`map_solver`), rounding
(:mod:`rounding`), the foldover-free map (:mod:`foldover`), extraction (:mod:`extract`,
:mod:`wrapped`), boundary fit and straddling (:mod:`boundary_fit`), untangling (:mod:`untangle`),
and the verdict (:mod:`quality`, :mod:`diagnosis`). :mod:`budget` refuses oversized runs first.
"""

from .mesher import HexMeshResult, default_hex_size, hex_mesh

__all__ = ["HexMeshResult", "default_hex_size", "hex_mesh"]
