"""compute_field: surface -> worker process -> result objects. Shared by the modal operator,
the batch script and the tests (which run without a window, where modal operators can't)."""

import dataclasses
import hashlib
import time

import numpy as np

from .blender import results
from .blender.geometry import InputError, surface_from_object
from .worker.job import HexMeshJob, SolveJob, WorkerError

from .solver_lib import options
from .solver_lib.options import ADDON, HexOptions, SolveOptions

#: the solver's choices under the names scripts driving the add-on use
METHODS, VARIETIES, METHOD_LABELS = options.FIELD_METHODS, options.VARIETIES, options.METHOD_LABELS
#: Above this estimated tet count the Compute operator asks before starting.
CONFIRM_TETS = 1_000_000


class ComputeCancelled(Exception):
    """The run was cancelled; nothing was created."""


def _label(option):
    """How the add-on names an option in messages: its property name ("Tet Size")."""
    return option.label


class _SettingsMethods:
    @classmethod
    def from_properties(cls, props):
        """Settings from the same-named attributes of ``props`` (the scene's property group, the
        add-on preferences, the headless driver's parsed flags)."""
        return cls(**{f.name: getattr(props, f.name) for f in dataclasses.fields(cls)})

    def solve_options(self, **overrides):
        """The validated ``SolveOptions`` of these settings (and ``overrides``, e.g. ``max_tets``);
        InputError names the bad setting by its property name."""
        try:
            return SolveOptions(**dataclasses.asdict(self), **overrides).validate(_label)
        except ValueError as exc:
            raise InputError(str(exc)) from None


#: The add-on's solver settings: the ``SolveOptions`` it offers (scene properties, preferences),
#: with their defaults; generated from the schema, so a new option offered by the add-on appears here.
Settings = dataclasses.make_dataclass(
    "Settings", [(o.name, o.type, dataclasses.field(default=o.default)) for o in SolveOptions.offered(ADDON)],
    bases=(_SettingsMethods,), kw_only=True)
Settings.__module__ = __name__
Settings.__doc__ = "Solver settings of the add-on: the SolveOptions it offers (the scene's FrameFieldSettings)."


def _cancelled(cancel):
    if cancel is None:
        return False
    if callable(cancel):
        return bool(cancel())
    return bool(cancel.is_set())


def surface_key(vertices, triangles, tet_size):
    """Hex digest identifying a world-space surface and tet size (when a tet mesh can be reused)."""
    digest = hashlib.sha1()
    for array in (vertices, triangles):
        digest.update(str(array.dtype).encode() + str(array.shape).encode())
        digest.update(array.tobytes())
    digest.update(repr(float(tet_size)).encode())
    return digest.hexdigest()


def reusable_tet_mesh(source, key):
    """(vertices, tets) of source's current result if it was solved on the surface ``key``."""
    field = results.field_object(source)
    if field is None or field.get("framefield_surface_key") != key:
        return None
    arrays = results.unpack_field(field)
    if arrays is None or "tets" not in arrays:
        return None
    return arrays["vertices"], arrays["tets"]


def tets_above(context, obj, settings, limit):
    """The estimated tet count of obj's surface at the settings' tet size when it exceeds
    ``limit``, else None (``mesh.tetrahedralize.tet_count_above``: an open surface's volume is
    only computed when its box could exceed the limit)."""
    from .solver_lib.mesh.tetrahedralize import tet_count_above

    vertices, triangles = surface_from_object(context, obj)
    return tet_count_above(vertices, triangles, tet_size=settings.tet_size, limit=limit)


def start_job(context, obj, settings, max_tets=None):
    """Check obj and the settings and start a worker on obj's evaluated world-space surface. -> SolveJob

    If obj's current result was computed on the same world-space surface with the same tet size,
    the worker reuses its tet mesh (fTetWild would give different tets for the same surface).
    max_tets: tet budget passed to the solver (None: the solver's default limit).
    """
    vertices, triangles = surface_from_object(context, obj)
    solve_options = settings.solve_options(**({} if max_tets is None else {"max_tets": int(max_tets)}))
    key = surface_key(vertices, triangles, settings.tet_size)
    job = SolveJob(vertices, triangles, solve_options, tet_mesh=reusable_tet_mesh(obj, key))
    job.surface_key = key
    return job.start()


def finish_job(context, obj, job, settings, display=None):
    """Collect a finished job (WorkerError on failure) and build the result collection."""
    try:
        data = job.collect()
        data["tet_mesh_reused"] = job.tet_mesh is not None
        started = time.perf_counter()
        coll = results.build_results(context, obj, _field_arrays(data), display=display)
        field = results.field_object(obj)
        field["framefield_surface_key"] = job.surface_key
        data["stage_seconds"]["build"] = time.perf_counter() - started
        field["framefield_report"] = format_summary(summary(data))
        if data["warnings"]:
            field["framefield_warnings"] = list(data["warnings"])
        return coll, data
    finally:
        job.cleanup()


def _field_arrays(data):
    """The save_npz arrays of a collected job (without the run's bookkeeping)."""
    return {k: v for k, v in data.items() if isinstance(v, np.ndarray)}


def compute_field(context, obj, settings, progress=None, cancel_event=None, poll_seconds=0.05,
                  max_tets=None, display=None):
    """Solve the field inside obj synchronously (the solver still runs in a worker process).

    progress(message) gets every message of the worker (``worker.protocol``: Progress, Warning,
    Done, Error). cancel_event: threading.Event or a callable returning True to cancel; it is
    checked after every batch of messages.
    Returns (collection, data dict). Raises InputError (bad object), WorkerError (solver
    failed) or ComputeCancelled; in all three cases no object was created.
    """
    job = start_job(context, obj, settings, max_tets=max_tets)
    _wait(job, progress, cancel_event, poll_seconds)
    return finish_job(context, obj, job, settings, display)


def default_hex_size(source):
    """The mesher's default hex size for source's result: its mean tet edge length (or None)."""
    field = results.field_object(source)
    return float(field["framefield_tet_edge"]) if field is not None and "framefield_tet_edge" in field else None


def start_hex_job(source, hex_size=None):
    """Start the hex mesher on source's packed field. -> HexMeshJob (InputError without a field or
    for a bad hex size)."""
    field = results.field_object(source)
    arrays = results.unpack_field(field) if field is not None else None
    if arrays is None or "rotations" not in arrays:
        raise InputError(f"'{source.name}' has no frame field: run Compute first")
    if hex_size is None or hex_size == HexOptions.option("hex_size").unset:
        hex_size = default_hex_size(source)
    diagonal = float(np.linalg.norm(np.ptp(arrays["vertices"], axis=0)))
    try:
        hex_options = HexOptions(hex_size=hex_size).validate(_label, diagonal=diagonal)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return HexMeshJob(arrays["vertices"], arrays["tets"], arrays["rotations"], hex_options).start()


def finish_hex_job(context, source, job):
    """Collect a finished hex job (WorkerError on failure) and build the hex objects. -> (cells, lines, data)"""
    from .blender import hexmesh_results

    try:
        data = job.collect()
        if len(data["hexes"]) == 0:
            raise WorkerError("no hex cells were extracted (is Hex Size larger than the object?)")
        cells, lines = hexmesh_results.build_hex_objects(source, data)
        return cells, lines, data
    finally:
        job.cleanup()


def hex_mesh_field(context, source, hex_size=None, progress=None, cancel_event=None, poll_seconds=0.05):
    """Hex mesh source's field synchronously (the mesher runs in a worker process).

    hex_size: target hex edge length in world units (None or 0: the mean tet edge length).
    progress and cancel_event as for :func:`compute_field`. Returns (cells object, iso-line
    object, data dict). Raises InputError, WorkerError or ComputeCancelled; then nothing was
    created and an earlier hex mesh is kept.
    """
    job = start_hex_job(source, hex_size)
    _wait(job, progress, cancel_event, poll_seconds)
    return finish_hex_job(context, source, job)


def _wait(job, progress, cancel_event, poll_seconds):
    try:
        while True:
            messages = job.poll(timeout=poll_seconds)
            if progress is not None:
                for message in messages:
                    progress(message)
            if _cancelled(cancel_event):
                raise ComputeCancelled("computation cancelled")
            if job.finished:
                break
    except BaseException:
        job.cancel()
        raise


def summary(data):
    """Short dict describing a result: frames, curves per type, energy, seconds per stage."""
    per_type = {kind: len(lines) for kind, lines in results.curves_by_type(data).items()}
    return {"frames": int(len(data["vertices"])), "tets": int(len(data["tets"])),
            "curves": per_type, "energy": float(data["energy"]),
            "seconds": float(data.get("seconds", float("nan"))),
            "stage_seconds": dict(data.get("stage_seconds", {})),
            "warnings": list(data.get("warnings", [])),
            "tet_mesh_reused": bool(data.get("tet_mesh_reused", False))}


def format_summary(info, wall_seconds=None):
    curves = ", ".join(f"{k}: {v}" for k, v in sorted(info["curves"].items())) or "none"
    text = (f"{info['frames']} frames, {info['tets']} tets, singular curves ({curves}), "
            f"energy {info['energy']:.6g}, solver {info['seconds']:.1f} s")
    if wall_seconds is not None:
        text += f", total {wall_seconds:.1f} s"
    stages = info.get("stage_seconds") or {}
    if stages:
        text += " [" + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items()) + "]"
    if info.get("tet_mesh_reused"):
        text += " (tet mesh of the previous result reused)"
    return text


__all__ = ["Settings", "compute_field", "start_job", "finish_job", "tets_above", "ComputeCancelled",
           "InputError", "WorkerError", "summary", "format_summary", "VARIETIES", "METHODS",
           "METHOD_LABELS", "CONFIRM_TETS", "hex_mesh_field", "start_hex_job", "finish_hex_job",
           "default_hex_size"]
