"""The solver's options: names, types, defaults, limits, help text and their one validation.

:class:`SolveOptions` (computing a field) and :class:`HexOptions` (hex meshing it) are frozen,
keyword-only dataclasses. Each field carries an :class:`Option` (``SolveOptions.schema()``) that
says how it is checked and where it is offered. Generated from them: the flags of the ``solve``,
``batch`` and ``hexmesh`` commands (``commands.arguments``), the add-on's scene properties and
preferences, its ``compute.Settings``, the flags of its headless driver and its worker request.
Adding an option is one field here (plus its use by the solver, if it is new to it).

Only the standard library is imported, so every layer may use this module.
"""

import dataclasses
import math
import numbers
import types

VARIETIES = ("octahedral", "odeco")
VARIETY_LABELS = {"octahedral": "Octahedral", "odeco": "Odeco"}
VARIETY_HELP = {
    "octahedral": "Cube-like frames: three orthogonal unit axes (hex meshing)",
    "odeco": "Orthogonal frames with a scale per axis (anisotropic; bars show the scales)",
}

FIELD_METHODS = ("rtr", "mbo", "mmbo", "mbo+rtr", "mmbo+rtr", "hybrid-mbo", "ray", "ray+rtr")
METHOD_LABELS = {
    "rtr": "RTR", "mbo": "MBO", "mmbo": "mMBO", "mbo+rtr": "MBO + RTR", "mmbo+rtr": "mMBO + RTR",
    "hybrid-mbo": "Hybrid MBO", "ray": "Ray et al.", "ray+rtr": "Ray et al. + RTR",
}
METHOD_HELP = {
    "rtr": "Riemannian trust region from a random start",
    "mbo": "MBO: alternate diffusion and projection onto the frame variety",
    "mmbo": "Modified MBO: MBO with a shrinking time step (robust, the usual first stage)",
    "mbo+rtr": "MBO, then Riemannian trust region to a local minimum",
    "mmbo+rtr": "Modified MBO, then Riemannian trust region to a local minimum",
    "hybrid-mbo": "MBO steps interleaved with exact projections",
    "ray": "Ray et al. 2016: L-BFGS over Euler angles (octahedral only; for comparison)",
    "ray+rtr": "Ray et al. 2016, then Riemannian trust region",
}
#: field methods that start from the Ray et al. baseline (octahedral only)
RAY_METHODS = ("ray", "ray+rtr")

#: how a point is projected onto a variety: batched Newton, the exact SDP, Ray et al.'s approximation
PROJECTION_METHODS = ("fast", "sdp", "ray")
#: how each diffusion step of MBO is solved: preconditioned CG, or the sparse-LU reference
LINEAR_SOLVERS = ("iterative", "direct")
#: boundary vertices on sharp creases: excluded from alignment, aligned to the crease tangent, or
#: treated like any other boundary vertex
CREASE_MODES = ("exclude", "tangent", "none")

#: seeds are stored as int64 and feed numpy's generators: 32 bits, as in most tools
SEED_MAX = 2 ** 32 - 1
#: a hex size giving more hexes than this along the bounding-box diagonal is refused (the map's
#: integer grid would have ~400^3 cells)
MAX_HEXES_PER_DIAGONAL = 400
#: the hex sizes (times the asked one) the hex mesher tries, in this order, after a first attempt the
#: judge finds not valid (``hex_retries`` of them); measured on HexMe's near misses, docs/hexmesh.md
HEX_RETRY_FACTORS = (1.04, 0.96, 1.08, 0.92)

#: where an option is offered: CLI = the solve / batch / hexmesh flags; ADDON = the add-on's scene
#: properties, preferences, ``compute.Settings`` and headless flags; HEADLESS = the headless flags only
CLI, ADDON, HEADLESS = "cli", "addon", "headless"
#: bpy's IntProperty holds a signed 32-bit integer: the add-on's integers stop here
ADDON_INT_MAX = 2 ** 31 - 1


@dataclasses.dataclass(frozen=True)
class Option:
    """How one option is checked and offered (built from a field of :class:`SolveOptions` or
    :class:`HexOptions` by ``schema()``).

    Attributes
    ----------
    name, type, default : the field's name, its type (str, int, float or bool) and default.
    optional : whether None is allowed (the field is annotated ``T | None``); ``none_means`` says
        what None stands for.
    help : one sentence: the command-line help and the add-on's tooltip.
    label : the add-on's name for it (property name, messages); default the title-cased name.
    choices, choice_labels, choice_help : the allowed values of a str option, their add-on labels
        and tooltips.
    low, high, low_open, high_open : the limits (None: unbounded); ``unit`` follows a limit in
        messages.
    addon_range : (low, high), the closed range the add-on offers (bpy properties cannot express
        open limits); inside the limits.
    unset : the add-on's stand-in for None (bpy properties cannot hold None).
    frontends : where it is offered (``CLI``, ``ADDON``, ``HEADLESS``).
    feeds : "solve" (a keyword of ``pipeline.solve``), "surface" (of
        ``mesh.tetrahedralize.tetrahedralize``), "hex" (of ``hexmesh.mesher.hex_mesh``) or None
        (folded into another option by ``solve_kwargs``); ``keyword`` is its name there.
    """

    name: str
    type: type
    default: object
    help: str
    label: str = None
    optional: bool = False
    none_means: str = None
    choices: tuple = None
    choice_labels: dict = None
    choice_help: dict = None
    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""
    addon_range: tuple = None
    unset: object = None
    frontends: tuple = (CLI, ADDON)
    feeds: str = "solve"
    keyword: str = None

    @property
    def flag(self):
        """Its command-line flag: ``--name`` (``--no-name`` for a switch that is on by default)."""
        dashed = self.name.replace("_", "-")
        return f"--no-{dashed}" if self.type is bool and self.default else f"--{dashed}"

    def limits(self, *, addon=False):
        """(low, high, low_open, high_open): the option's limits, or the add-on's closed range."""
        if addon and self.addon_range is not None:
            return self.addon_range[0], self.addon_range[1], False, False
        high = self.high
        if addon and self.type is int:
            high = ADDON_INT_MAX if high is None else min(high, ADDON_INT_MAX)
        return self.low, high, self.low_open, self.high_open

    def requirement(self, value, *, addon=False):
        """``"must be ..., got VALUE"`` if ``value`` breaks a type or numeric limit, else None."""
        if value is None and self.optional:
            return None
        low, high, low_open, high_open = self.limits(addon=addon)
        unit = f" {self.unit}" if self.unit else ""
        if self.type is bool:
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if self.type is str:
            return None if isinstance(value, str) else f"must be a string, got {value!r}"
        integer = self.type is int
        if isinstance(value, bool) or not isinstance(value, numbers.Integral if integer else numbers.Real):
            kind = "an integer" if integer else "a number"
            if integer and low is not None and high is not None:
                kind += f" in {low}..{high}"
            return f"must be {kind}, got {value!r}"
        if not integer and not math.isfinite(value):
            return f"must be a finite number, got {value!r}"
        if integer and low is not None and high is not None and not low <= value <= high:
            return f"must be an integer in {low}..{high}{unit}, got {value}"
        if low is not None and (value <= low if low_open else value < low):
            bound = "a positive number" if low_open and low == 0 else (
                f"greater than {low:g}" if low_open else f"at least {low:g}")
            return f"must be {bound}{unit}, got {value:g}"
        if high is not None and (value >= high if high_open else value > high):
            return f"must be {'less than' if high_open else 'at most'} {high:g}{unit}, got {value:g}"
        return None

    def error(self, value, name=None, *, addon=False):
        """The full message for a bad ``value`` (``name`` as the user spells the option), or None."""
        name = self.name if name is None else name
        if self.choices is not None and isinstance(value, str) and value not in self.choices:
            return f"unknown {name} {value!r}; choose one of {', '.join(map(repr, self.choices))}"
        requirement = self.requirement(value, addon=addon)
        return None if requirement is None else f"{name} {requirement}"


def _option(default, help, **spec):
    """A dataclass field whose :class:`Option` ``schema()`` completes with the name and type."""
    return dataclasses.field(default=default, metadata={"option": dict(spec, help=help)})


class _Schema:
    """What :class:`SolveOptions` and :class:`HexOptions` share: the schema, one validation,
    conversion to and from plain dicts (the worker request, the batch settings)."""

    @classmethod
    def schema(cls):
        """The :class:`Option` of every field, in field order."""
        cached = cls.__dict__.get("_schema_cache")
        if cached is None:
            cached = tuple(_build_option(f) for f in dataclasses.fields(cls))
            cls._schema_cache = cached
        return cached

    @classmethod
    def option(cls, name):
        for option in cls.schema():
            if option.name == name:
                return option
        raise KeyError(name)

    @classmethod
    def offered(cls, frontend):
        """The options offered by ``frontend`` (``HEADLESS`` includes the ``ADDON`` ones)."""
        wanted = (ADDON, HEADLESS) if frontend == HEADLESS else (frontend,)
        return tuple(o for o in cls.schema() if any(f in o.frontends for f in wanted))

    @classmethod
    def check(cls, spelling=None, **values):
        """Raise ValueError for the first bad value among ``values`` (option name -> value);
        ``spelling(option)`` is how the message names an option (default its name)."""
        for name, value in values.items():
            option = cls.option(name)
            message = option.error(value, option.name if spelling is None else spelling(option))
            if message is not None:
                raise ValueError(message)

    def validate(self, spelling=None):
        """Return self if every option is valid, else raise ValueError naming the first bad one
        (``spelling(option)``, e.g. its flag, default its name)."""
        self.check(spelling, **{o.name: getattr(self, o.name) for o in self.schema()})
        return self

    @classmethod
    def from_dict(cls, values, spelling=None):
        """Validated options from a plain dict (JSON); unknown names are a ValueError. Integers
        given for float options become floats."""
        unknown = sorted(set(values) - {o.name for o in cls.schema()})
        if unknown:
            raise ValueError(f"unknown {cls.__name__} option(s): {', '.join(unknown)}")
        values = {name: float(v) if cls.option(name).type is float and isinstance(v, int)
                  and not isinstance(v, bool) else v for name, v in values.items()}
        return cls(**values).validate(spelling)

    @classmethod
    def from_attributes(cls, obj, spelling=None, frontend=None):
        """Validated options from the same-named attributes of ``obj`` (argparse namespace, bpy
        property group): those offered by ``frontend`` (default all), the rest left at default."""
        options = cls.schema() if frontend is None else cls.offered(frontend)
        return cls(**{o.name: getattr(obj, o.name) for o in options}).validate(spelling)

    def to_dict(self, frontend=None):
        """{name: value} of every option, or of those ``frontend`` offers."""
        options = self.schema() if frontend is None else self.offered(frontend)
        return {o.name: getattr(self, o.name) for o in options}

    def kwargs(self, feeds):
        """{keyword: value} of the options that feed ``feeds`` (see :class:`Option`)."""
        return {o.keyword: getattr(self, o.name) for o in self.schema() if o.feeds == feeds}


def _build_option(f):
    annotation, optional = f.type, False
    if isinstance(annotation, types.UnionType):
        members = [t for t in annotation.__args__ if t is not type(None)]
        annotation, optional = members[0], len(members) < len(annotation.__args__)
    spec = dict(f.metadata["option"])
    spec.setdefault("label", f.name.replace("_", " ").title())
    spec.setdefault("keyword", f.name)
    return Option(name=f.name, type=annotation, default=f.default, optional=optional, **spec)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SolveOptions(_Schema):
    """The options of computing a field (``pipeline.solve``, and for surfaces
    ``mesh.tetrahedralize.tetrahedralize``). ``solve_kwargs()`` and ``surface_kwargs()`` give
    those functions' keyword arguments."""

    variety: str = _option(
        "octahedral", "Kind of frame: octahedral (cube symmetry) or odeco (with scales)",
        choices=VARIETIES, choice_labels=VARIETY_LABELS, choice_help=VARIETY_HELP)
    method: str = _option(
        "mmbo+rtr", "Optimisation method for the field energy",
        choices=FIELD_METHODS, choice_labels=METHOD_LABELS, choice_help=METHOD_HELP)
    tet_size: float = _option(
        0.05, "Target tet edge length for surfaces, relative to the bounding-box diagonal (halving it "
              "gives about 8x more tets)",
        low=0.0, high=1.0, low_open=True, high_open=True, unit="(a fraction of the bounding-box diagonal)",
        addon_range=(0.005, 0.5), feeds="surface")
    seed: int = _option(
        0, "Random seed of the initial field (same seed and tets: same result)", low=0, high=SEED_MAX)
    max_iterations: int = _option(
        200, "Maximum iterations of each optimisation stage (MBO, RTR)", label="Iteration Cap",
        low=1, addon_range=(1, 100_000))
    refine: bool = _option(
        True, "After RTR, try blur-and-polish rounds that move to lower nearby minima (many on small "
              "meshes, none on large ones)", frontends=(ADDON,), feeds=None)
    refine_budget: int | None = _option(
        None, "RTR iterations for the blur-and-polish rounds after RTR (0: none)",
        none_means="scaled to the mesh size", low=0, frontends=(CLI,))
    max_tets: int = _option(
        2_000_000, "Refuse surfaces whose estimated tet count at the tet size exceeds this",
        label="Tet Budget", low=1, frontends=(CLI, HEADLESS), feeds="surface")
    simplify: bool = _option(
        True, "Simplify the surface within 0.4 of fTetWild's envelope before fTetWild (fTetWild's cost "
              "follows the input triangles)", feeds="surface")
    envelope: float | None = _option(
        None, "How far (fraction of the bounding-box diagonal) fTetWild may move a surface",
        none_means="a tenth of the tet size, at most 0.005", low=0.0, high=0.5, low_open=True,
        high_open=True, unit="(a fraction of the bounding-box diagonal)", frontends=(CLI,),
        feeds="surface", keyword="epsilon")
    crease_mode: str = _option(
        "exclude", "Boundary vertices on sharp creases: exclude from alignment, align to the crease "
                   "tangent, or treat like any boundary vertex", choices=CREASE_MODES, frontends=(CLI,))
    crease_angle: float = _option(
        45.0, "Dihedral angle (degrees) beyond which a boundary edge is a crease", low=0.0, high=180.0,
        high_open=True, unit="degrees", frontends=(CLI,), keyword="crease_angle_deg")
    singularities: bool = _option(True, "Extract the singular curves", frontends=(CLI,))
    linear_solver: str = _option(
        "iterative", "How each MBO diffusion step is solved", choices=LINEAR_SOLVERS,
        choice_labels={"iterative": "Iterative", "direct": "Direct"},
        choice_help={"iterative": "Preconditioned conjugate gradients, warm-started (fast)",
                     "direct": "Sparse LU of the diffusion matrix (the exact reference; slow on large meshes)"})

    def solve_kwargs(self):
        """Keyword arguments of ``pipeline.solve`` (``refine=False`` is a refinement budget of 0)."""
        kwargs = self.kwargs("solve")
        if not self.refine:
            kwargs["refine_budget"] = 0
        return kwargs

    def surface_kwargs(self):
        """Keyword arguments of ``mesh.tetrahedralize.tetrahedralize``: tet_size, max_tets, simplify, epsilon."""
        return self.kwargs("surface")


@dataclasses.dataclass(frozen=True, kw_only=True)
class HexOptions(_Schema):
    """The options of hex meshing a field (``hexmesh.mesher.hex_mesh``)."""

    hex_size: float | None = _option(
        None, "Target hex edge length in mesh units", none_means="the mean tet edge length",
        low=0.0, low_open=True, unset=0.0, feeds="hex")
    hex_retries: int = _option(
        len(HEX_RETRY_FACTORS), "When the hex mesh is not valid, try again with up to this many other hex "
                                "sizes (slightly larger and smaller) and keep the first valid one",
        low=0, high=len(HEX_RETRY_FACTORS), frontends=(CLI,), feeds="hex", keyword="retries")

    def validate(self, spelling=None, *, diagonal=None):
        """As for every option set, and with ``diagonal`` (the domain's bounding-box diagonal) a
        hex size giving more than :data:`MAX_HEXES_PER_DIAGONAL` hexes along it is refused."""
        super().validate(spelling)
        if diagonal is not None and self.hex_size is not None and diagonal / self.hex_size > MAX_HEXES_PER_DIAGONAL:
            option = self.option("hex_size")
            name = option.name if spelling is None else spelling(option)
            raise ValueError(f"{name} {self.hex_size:g} is too small for a domain of diagonal {diagonal:.3g} "
                             f"(at most {MAX_HEXES_PER_DIAGONAL} hexes along it)")
        return self


_SOLVE_DEFAULTS = SolveOptions()
#: the defaults, under the names the solver's functions take as keyword defaults
DEFAULT_VARIETY = _SOLVE_DEFAULTS.variety
DEFAULT_METHOD = _SOLVE_DEFAULTS.method
DEFAULT_SEED = _SOLVE_DEFAULTS.seed
DEFAULT_MAX_ITERATIONS = _SOLVE_DEFAULTS.max_iterations
DEFAULT_CREASE_MODE = _SOLVE_DEFAULTS.crease_mode
DEFAULT_CREASE_ANGLE = _SOLVE_DEFAULTS.crease_angle
#: target tet edge length for surfaces, as a fraction of the bounding-box diagonal
DEFAULT_TET_SIZE = _SOLVE_DEFAULTS.tet_size
#: surfaces whose estimated tet count exceeds this are refused before fTetWild runs
DEFAULT_MAX_TETS = _SOLVE_DEFAULTS.max_tets
#: the blur-and-polish refinement rounds after RTR run unless switched off
DEFAULT_REFINE = _SOLVE_DEFAULTS.refine
DEFAULT_LINEAR_SOLVER = _SOLVE_DEFAULTS.linear_solver
#: how many other hex sizes the hex mesher tries after a first attempt that is not valid
DEFAULT_HEX_RETRIES = HexOptions().hex_retries
