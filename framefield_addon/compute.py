"""compute_field: surface -> worker process -> result objects. Shared by the modal operator,
the batch script and the tests (which run without a window, where modal operators can't)."""

import hashlib
import os
from dataclasses import dataclass, fields

from . import results
from .geometry import InputError, surface_from_object
from .job import WorkerError, WorkerJob

VARIETIES = ("octahedral", "odeco")
METHODS = ("rtr", "mbo", "mmbo", "mbo+rtr", "mmbo+rtr", "hybrid-mbo", "ray", "ray+rtr")


class ComputeCancelled(Exception):
    """The run was cancelled; nothing was created."""


@dataclass
class Settings:
    """Solver and display options (mirrors the scene property group FrameFieldSettings)."""
    variety: str = "octahedral"
    method: str = "mmbo+rtr"
    edge_length_fac: float = 0.05
    seed: int = 0
    max_iterations: int = 200
    refine: bool = True
    glyph_size: float = 0.03
    display_density: float = 1.0
    slice_axis: str = "Z"
    slice_offset: float = 0.0
    slice_thickness: float = 0.0
    show_tet_mesh: bool = False

    @classmethod
    def from_properties(cls, props):
        return cls(**{f.name: getattr(props, f.name) for f in fields(cls)})

    def solver_options(self):
        return {"variety": self.variety, "method": self.method, "seed": self.seed,
                "edge_length_fac": self.edge_length_fac, "max_iterations": self.max_iterations,
                "refine": self.refine}


def _cancelled(cancel):
    if cancel is None:
        return False
    if callable(cancel):
        return bool(cancel())
    return bool(cancel.is_set())


def surface_key(vertices, triangles, edge_length_fac):
    """Hex digest identifying a world-space surface and tet size (when a tet mesh can be reused)."""
    digest = hashlib.sha1()
    for array in (vertices, triangles):
        digest.update(str(array.dtype).encode() + str(array.shape).encode())
        digest.update(array.tobytes())
    digest.update(repr(float(edge_length_fac)).encode())
    return digest.hexdigest()


def reusable_tet_mesh(obj_name, key):
    """Path of the field npz of obj's current result if it was solved on the surface ``key``."""
    coll = results.find_results(obj_name)
    if coll is None or coll.get("framefield_surface_key") != key:
        return ""
    path = coll.get("framefield_field_npz", "")
    return path if path and os.path.exists(path) else ""


def start_job(context, obj, settings):
    """Check obj and start a worker on its evaluated world-space surface. -> WorkerJob

    If obj's current result was computed on the same world-space surface with the same tet size,
    the worker reuses its tet mesh (fTetWild would give different tets for the same surface).
    """
    vertices, triangles = surface_from_object(context, obj)
    if settings.variety not in VARIETIES:
        raise InputError(f"unknown variety {settings.variety!r}")
    key = surface_key(vertices, triangles, settings.edge_length_fac)
    options = settings.solver_options()
    options["tet_mesh_npz"] = reusable_tet_mesh(obj.name, key)
    job = WorkerJob(vertices, triangles, options)
    job.surface_key = key
    return job.start()


def finish_job(context, obj, job, settings):
    """Collect a finished job (WorkerError on failure) and build the result collection."""
    try:
        data = job.collect()
        data["tet_mesh_reused"] = bool(job.options.get("tet_mesh_npz"))
        coll = results.build_results(context, obj.name, data, settings)
        coll["framefield_surface_key"] = job.surface_key
        return coll, data
    finally:
        job.cleanup()


def compute_field(context, obj, settings, progress=None, cancel_event=None, poll_seconds=0.05):
    """Solve the field inside obj synchronously (the solver still runs in a worker process).

    progress(message: dict) gets every JSON line of the worker ({"stage", "iteration",
    "energy", "tau"} or {"done": True}). cancel_event: threading.Event or a callable returning
    True to cancel; it is checked after every batch of progress lines.
    Returns (collection, data dict). Raises InputError (bad object), WorkerError (solver
    failed) or ComputeCancelled; in all three cases no object was created.
    """
    job = start_job(context, obj, settings)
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
    return finish_job(context, obj, job, settings)


def summary(data):
    """Short dict describing a result: frames, curves per type, energy, seconds."""
    per_type = {kind: len(lines) for kind, lines in results.curves_by_type(data).items()}
    return {"frames": int(len(data["vertices"])), "tets": int(len(data["tets"])),
            "curves": per_type, "energy": float(data["energy"]),
            "seconds": float(data.get("total_seconds", float("nan"))),
            "tet_mesh_reused": bool(data.get("tet_mesh_reused", False))}


def format_summary(info, wall_seconds=None):
    curves = ", ".join(f"{k}: {v}" for k, v in sorted(info["curves"].items())) or "none"
    text = (f"{info['frames']} frames, {info['tets']} tets, singular curves ({curves}), "
            f"energy {info['energy']:.6g}, solver {info['seconds']:.1f} s")
    if wall_seconds is not None:
        text += f", total {wall_seconds:.1f} s"
    if info.get("tet_mesh_reused"):
        text += " (tet mesh of the previous result reused)"
    return text


__all__ = ["Settings", "compute_field", "start_job", "finish_job", "ComputeCancelled",
           "InputError", "WorkerError", "summary", "format_summary", "VARIETIES", "METHODS"]
