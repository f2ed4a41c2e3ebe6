"""Names of the choices the solver offers, with their defaults.

The one home of these names: the CLI, ``pipeline``, the add-on's properties, its ``Settings`` and
its worker all read them from here. No imports, so every layer may use it.
"""

VARIETIES = ("octahedral", "odeco")
VARIETY_LABELS = {"octahedral": "Octahedral", "odeco": "Odeco"}

FIELD_METHODS = ("rtr", "mbo", "mmbo", "mbo+rtr", "mmbo+rtr", "hybrid-mbo", "ray", "ray+rtr")
METHOD_LABELS = {
    "rtr": "RTR", "mbo": "MBO", "mmbo": "mMBO", "mbo+rtr": "MBO + RTR", "mmbo+rtr": "mMBO + RTR",
    "hybrid-mbo": "Hybrid MBO", "ray": "Ray et al.", "ray+rtr": "Ray et al. + RTR",
}
#: field methods that start from the Ray et al. baseline (octahedral only)
RAY_METHODS = ("ray", "ray+rtr")

#: how a point is projected onto a variety: batched Newton, the exact SDP, Ray et al.'s approximation
PROJECTION_METHODS = ("fast", "sdp", "ray")
#: how each diffusion step of MBO is solved: preconditioned CG, or the sparse-LU reference
LINEAR_SOLVERS = ("iterative", "direct")
PRECONDITIONERS = ("jacobi", "amg")
#: boundary vertices on sharp creases: excluded from alignment, aligned to the crease tangent, or
#: treated like any other boundary vertex
CREASE_MODES = ("exclude", "tangent", "none")

DEFAULT_VARIETY = "octahedral"
DEFAULT_METHOD = "mmbo+rtr"
DEFAULT_SEED = 0
#: seeds are stored as int64 and feed numpy's generators: 32 bits, as in most tools
SEED_MAX = 2 ** 32 - 1
DEFAULT_MAX_ITERATIONS = 200
DEFAULT_CREASE_MODE = "exclude"
DEFAULT_CREASE_ANGLE = 45.0
DEFAULT_LINEAR_SOLVER = "iterative"
DEFAULT_PRECONDITIONER = "jacobi"
#: target tet edge length for surfaces, as a fraction of the bounding-box diagonal
DEFAULT_TET_SIZE = 0.05
#: surfaces whose estimated tet count exceeds this are refused before fTetWild runs
DEFAULT_MAX_TETS = 2_000_000
#: the blur-and-polish refinement rounds after RTR run unless switched off
DEFAULT_REFINE = True
