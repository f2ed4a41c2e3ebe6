"""Typed reports of the hex mesher's stages, one dataclass per stage, and the whole run's report.

Each stage of :data:`mesher.STAGES` returns its report; :class:`HexMeshReport` holds them by stage
name with the seconds each took. ``HexMeshReport.as_dict()`` is the JSON form written by
``hexmesh --report`` and ``solve --hex-out --report`` and stored in the add-on's results: one key
per stage (its fields), plus ``hex_size``, ``seconds``, ``attempts`` (one :class:`AttemptReport`
per hex size tried), ``chosen_attempt`` and ``features``. The last stage, ``validity``, is the verdict:
``report["validity"]["valid"]``, ``["reason"]``, ``["coverage"]``, ...
"""

from dataclasses import asdict, dataclass, field

from .quality import Validity

__all__ = ["FramesReport", "CutReport", "ParametrizationReport", "RoundingReport", "UntangleMapReport",
           "ExtractionReport", "BoundaryFitReport",
           "UntangleReport", "StraddleReport", "RimSnapReport", "FeatureSnapReport", "ValidityReport", "AttemptReport",
           "HexMeshReport"]


@dataclass(frozen=True)
class FramesReport:
    """Per-tet frames and face matchings; ``straightening_moves`` re-matched faces
    (:mod:`straighten`) that took the singular edges from ``singular_edges_before``."""

    singular_edges_before: int
    straightening_moves: int


@dataclass(frozen=True)
class CutReport:
    """Combing and the reduced cut: ``spanning_tree_complement`` cut faces before reduction,
    ``reduced`` after; ``singular_edges`` count by type; ``off_axis`` singular edges whose
    holonomy has no rotation axis; ``aligned_vertices`` moved onto their singular edges' axes."""

    spanning_tree_complement: int
    reduced: int
    singular_edges: dict
    off_axis: int
    aligned_vertices: int


@dataclass(frozen=True)
class ParametrizationReport:
    """The continuous seamless map: system sizes, least-squares residual, solver iterations, the
    tets whose map Jacobian has det <= 0 (``flipped_tets``), and the boundary faces at the ends of
    singular curves that run along the surface (``tangential_end_faces``) with how many of them
    kept their planes (``tangential_planes_kept``: all or none, whichever map folds less); the
    boundary faces whose axis the crease rule changes (``crease_rule_faces``, 0 where it changes
    none) and whether the rule was kept (``crease_rule_kept``: the map with it folds no more)."""

    unknowns: int
    reduced_unknowns: int
    constraints: int
    integer_forms: int
    residual: float
    iterations: int
    flipped_tets: int
    boundary_vertices_freed: int
    tangential_end_faces: int = 0
    tangential_planes_kept: int = 0
    crease_rule_faces: int = 0
    crease_rule_kept: bool = True


@dataclass(frozen=True)
class RoundingReport:
    """Greedy integer rounding: rounds, re-solves, forms left unrounded, the final residual and
    largest distance of a rounded form from its integer, and the flipped tets of the rounded map."""

    rounds: int
    solves: int
    unrounded: int
    residual: float
    form_error: float
    flipped_tets: int


@dataclass(frozen=True)
class UntangleMapReport:
    """The mesher's ``untangle_map`` stage: tets with det(grad u) <= 0 before and after, flat or
    flipped tets the constraints determine, the lowest ``det(h grad u)`` before and after, the constraint residual
    after, L-BFGS iterations and continuation rounds."""

    flipped_before: int
    flipped_after: int
    fixed_by_constraints: int
    min_det_before: float
    min_det_after: float
    constraint_residual: float
    iterations: int
    rounds: int


@dataclass(frozen=True)
class ExtractionReport:
    """Hex cells of the integer grid: ``skipped_cells`` by reason, quads shared by more than two
    hexes, hex vertices placed beyond the surface by extrapolating the map of the last tet,
    cut-face translations that were not integers, and ``separated_copies``: hex vertices whose
    copies (the corner found from each of its cells) lay apart and were joined as one grid point
    (extrapolated from different tets, or found in two sheets where the map folds), and
    ``filled_cells``: cells the walks lost, put back (the one cell of a closed cavity, or a lost
    cell whose notch names its missing corner), and ``clamped_corners``: extrapolated corners
    farther than the reach from where their walk left the last tet (a nearly flat tet's map),
    placed there instead."""

    skipped_cells: dict
    non_manifold_faces: int
    extrapolated_vertices: int
    non_integer_translations: int
    separated_copies: int = 0
    filled_cells: int = 0
    clamped_corners: int = 0


@dataclass(frozen=True)
class BoundaryFitReport:
    """The mesher's ``fit_boundary`` stage: boundary vertices moved onto the surface, the largest
    distance of a boundary-quad vertex from the surface before and after (in hex sizes), vertices
    left off the surface (rims of holes), and smoothing moves undone for quality."""

    projected_vertices: int
    max_distance_before: float
    max_distance_after: float
    rim_vertices: int
    undone_moves: int


@dataclass(frozen=True)
class UntangleReport:
    """Hex vertices moved by the stage (``moved_vertices``): one at a time (:func:`untangle.untangle_hexes`,
    in ``rounds``), then together around the hexes left inverted (``inverted_after_greedy``;
    :func:`untangle_slab.untangle_hexes_slab`), ``inverted_after`` the hexes inverted at the end
    (after ``split_vertices`` copies of pinched vertices of hexes still inverted were added and
    solved again, where that gained: :func:`untangle_slab.split_pinches`); ``dropped_hexes`` the caps of
    quads of three hexes dropped first (:func:`fins.drop_stacked_hexes`); SJ figures from before the
    stage."""

    moved_vertices: int
    rounds: int
    min_before: float
    frac_above_0_before: float
    inverted_after_greedy: int = 0
    inverted_after: int = 0
    split_vertices: int = 0
    dropped_hexes: int = 0


@dataclass(frozen=True)
class StraddleReport:
    """The mesher's ``straddle`` stage: boundary vertices moved (``moved_vertices``, by either
    step) along their normals so their quads straddle the surface instead of lying inscribed, and
    the largest such move (``max_move``, in hex sizes); then the near misses pulled onto the
    surface (:func:`boundary_fit.pull_quads_to_surface`): ``pulled_vertices``, and the boundary
    quads beyond the judge's tolerance before and after the pull."""

    moved_vertices: int
    max_move: float
    pulled_vertices: int = 0
    quads_off_before_pull: int = 0
    quads_off_after_pull: int = 0


@dataclass(frozen=True)
class RimSnapReport:
    """The mesher's ``rim_snap`` stage (only when boundary quads are still off the surface after
    the near-miss pull): the far corners of those quads snapped onto the surface cluster by
    cluster (:func:`rim_snap.snap_off_corners`): ``clusters`` tried and ``kept``, ``snapped_corners``
    (of the clusters kept), ``moved_vertices``, the boundary quads beyond the judge's tolerance
    and the inverted hexes before and after, the ``work`` of its slab solves and whether the bound
    on it (:data:`rim_snap.MAX_WORK`) stopped the tries (``out_of_work``)."""

    clusters: int
    kept: int
    snapped_corners: int
    moved_vertices: int
    quads_off_before: int
    quads_off_after: int
    inverted_before: int
    inverted_after: int
    work: int = 0
    out_of_work: bool = False


@dataclass(frozen=True)
class FeatureSnapReport:
    """The mesher's ``feature_snap`` stage (only when no boundary quad is off the surface and no
    hex is inverted): the hex mesh's crease vertices within reach of a crease (``candidates``),
    those moved onto it or onto a corner (``moved``, :func:`feature_snap.snap_to_features`), and
    the crease curves and corners met before and after (:mod:`features`)."""

    candidates: int
    moved: int
    curves_met_before: int
    curves_met_after: int
    corners_met_before: int
    corners_met_after: int


@dataclass(frozen=True)
class ValidityReport(Validity):
    """The judge's verdict on the result (:class:`quality.Validity`: ``valid``, ``reason``,
    ``coverage``, ``inverted_hexes``, ``max_boundary_distance`` in h, ...) and, when it is not
    valid, the stage to blame and why (:func:`diagnosis.failure_cause`): ``failed_stage`` a stage
    name, ``cause`` a sentence with counts and locations."""

    failed_stage: str = ""
    cause: str = ""

    @property
    def verdict(self):
        """``"valid"`` or ``"NOT VALID: <reason>"``."""
        return "valid" if self.valid else f"NOT VALID: {self.reason}"


@dataclass(frozen=True)
class AttemptReport:
    """One pass of the stages at one hex size (:func:`mesher.hex_mesh` tries others when the first
    is not valid): ``hex_size`` and its ``factor`` times the asked one, the judge's verdict
    (``valid``, ``reason``, ``inverted_hexes``, ``boundary_faces_off_surface``,
    ``max_boundary_distance`` in h), ``hexes``, the attempt's ``seconds`` and whether its rim snap
    ran out of work (:class:`RimSnapReport`'s ``out_of_work``)."""

    hex_size: float
    factor: float
    valid: bool
    reason: str
    hexes: int
    inverted_hexes: int
    boundary_faces_off_surface: int
    max_boundary_distance: float
    seconds: float
    snap_out_of_work: bool = False


@dataclass
class HexMeshReport:
    """The report of one :func:`mesher.hex_mesh` run.

    hex_size : float, of the chosen attempt; stages : stage name -> that stage's report (in run
    order; a stage that did not run has none), of the chosen attempt; quality :
    :func:`quality.quality_stats` of the result; seconds : stage name -> seconds of the chosen
    attempt, plus ``"other_attempts"`` (the seconds of the attempts not chosen) when there were
    some; attempts : one :class:`AttemptReport` per hex size tried, in order (the first at the
    asked size); chosen_attempt : the index in ``attempts`` of the result; features : the
    result's :class:`features.FeatureMatch` (crease curves on hex edges, corners on hex vertices;
    beside the verdict, not part of it), or None.
    """

    hex_size: float
    stages: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    attempts: list = field(default_factory=list)
    chosen_attempt: int = 0
    features: object = None

    def __getitem__(self, stage):
        return self.stages[stage]

    def __contains__(self, stage):
        return stage in self.stages

    @property
    def validity(self):
        """The :class:`ValidityReport` of the run (its ``validity`` stage), or None."""
        return self.stages.get("validity")

    def as_dict(self):
        """JSON-ready form: ``{"hex_size", <stage>: {fields}, ..., "quality", "seconds", "attempts":
        [{fields}, ...], "chosen_attempt", "features": {fields} or None}``."""
        out = {"hex_size": self.hex_size}
        out.update({name: asdict(r) for name, r in self.stages.items()})
        out["quality"] = dict(self.quality)
        out["seconds"] = {k: round(v, 3) for k, v in self.seconds.items()}
        out["attempts"] = [asdict(a) for a in self.attempts]
        out["chosen_attempt"] = self.chosen_attempt
        out["features"] = None if self.features is None else asdict(self.features)
        return out
