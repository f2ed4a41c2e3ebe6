"""FrameField solver library: algebraic volumetric frame fields (Palmer, Bommes, Solomon 2020).

Pure numpy/scipy/cvxpy; never imports bpy. See docs/ARCHITECTURE.md for the module map.
"""

__version__ = "0.1.0"
