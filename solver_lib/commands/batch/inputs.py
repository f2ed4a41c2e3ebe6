"""Batch inputs: which meshes INPUTS name, what each one's outputs are called, and whether they are current.

A mesh is one file (``.mesh``, ``.vtk``, a surface, ...) or a TetGen ``.node``/``.ele`` pair. Its
outputs carry the stem plus a short hash of the resolved path, so two ``box.mesh`` files from
different folders never write the same names.
"""

import glob
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from ...mesh.io import SUPPORTED

__all__ = ["MeshJob", "discover", "earlier_outcome"]

_GLOB_CHARS = set("*?[")


@dataclass(frozen=True)
class MeshJob:
    """One mesh of a batch: ``path`` (resolved), ``files`` (the files it is read from), ``name``
    (the stem of its outputs in the output folder)."""

    path: Path
    files: tuple
    name: str

    def read_files(self):
        """{file name: bytes} of every file the mesh is read from (a .node/.ele pair is two)."""
        return {p.name: p.read_bytes() for p in self.files}

    def sha256(self):
        """Hash of the mesh's content (all its files, in order)."""
        h = hashlib.sha256()
        for p in self.files:
            h.update(p.name.encode())
            with open(p, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
        return h.hexdigest()

    def outputs(self, out_dir):
        """Paths of the mesh's field (.npz), summary (.json), singular curves (.curves.obj) and
        failure record (.failed.json, written instead of the others when the mesh fails)."""
        out_dir = Path(out_dir)
        return {"npz": out_dir / f"{self.name}.npz", "summary": out_dir / f"{self.name}.json",
                "curves": out_dir / f"{self.name}.curves.obj", "failure": out_dir / f"{self.name}.failed.json"}


def _job(path):
    path = path.resolve()
    suffix = path.suffix.lower()
    if suffix in (".node", ".ele"):
        path = path.with_suffix(".node")
        files = (path, path.with_suffix(".ele"))
        missing = [str(p) for p in files if not p.is_file()]
        if missing:
            raise ValueError(f"TetGen mesh needs both .node and .ele; missing {', '.join(missing)}")
    else:
        files = (path,)
    tag = hashlib.sha1(str(path).encode()).hexdigest()[:8]
    return MeshJob(path=path, files=files, name=f"{path.stem}-{tag}")


def _is_mesh(path):
    return path.is_file() and path.suffix.lower() in SUPPORTED


def _expand(item):
    if _GLOB_CHARS & set(item):
        found = sorted(Path(p) for p in glob.glob(os.path.expanduser(item), recursive=True))
        meshes = [p for p in found if _is_mesh(p)]
        for d in (p for p in found if p.is_dir()):
            meshes.extend(_folder_meshes(d))
        if not meshes:
            raise ValueError(f"{item!r} matches no mesh file ({', '.join(SUPPORTED)})")
        return meshes
    path = Path(os.path.expanduser(item))
    if path.is_dir():
        meshes = _folder_meshes(path)
        if not meshes:
            raise ValueError(f"folder {path} holds no mesh file ({', '.join(SUPPORTED)})")
        return meshes
    if not path.exists():
        raise ValueError(f"input not found: {path}")
    if path.suffix.lower() not in SUPPORTED:
        raise ValueError(f"unsupported mesh format {path.suffix or '(no extension)'!r} for {path}; "
                         f"supported: {', '.join(SUPPORTED)}")
    return [path]


def _folder_meshes(folder):
    return sorted(p for p in folder.rglob("*") if _is_mesh(p))


def discover(inputs):
    """MeshJobs for INPUTS (files, folders searched recursively, glob patterns), in the order given.

    A mesh named twice (a file and a pattern that matches it, or both halves of a .node/.ele pair)
    is kept once. Raises ValueError for an input that names no mesh, before any work starts.
    """
    if not inputs:
        raise ValueError("no inputs given")
    jobs, seen = [], set()
    for item in inputs:
        for path in _expand(str(item)):
            job = _job(path)
            if job.path not in seen:
                seen.add(job.path)
                jobs.append(job)
    return jobs


def _read_record(path):
    try:
        with open(path, encoding="utf-8") as fh:
            record = json.load(fh)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("batch"), dict) else None


def earlier_outcome(job, out_dir, settings, input_sha256, limits):
    """What an earlier run left for ``job`` with the same input content and ``settings``.

    Returns ``("ok", summary)`` when its summary JSON and outputs exist, ``("failed", record)``
    when its failure record also matches ``limits`` (a mesh that failed under a time or memory
    limit may pass under another), else None: the mesh is to be computed.
    """
    paths = job.outputs(out_dir)
    summary = _read_record(paths["summary"])
    if summary is not None and summary["batch"].get("input_sha256") == input_sha256 \
            and summary["batch"].get("settings") == settings:
        needed = ["npz"] + (["curves"] if settings.get("singularities") else [])
        if all(paths[k].is_file() for k in needed):
            return "ok", summary
    failure = _read_record(paths["failure"])
    if failure is not None and failure["batch"].get("input_sha256") == input_sha256 \
            and failure["batch"].get("settings") == settings and failure["batch"].get("limits") == limits:
        return "failed", failure
    return None
