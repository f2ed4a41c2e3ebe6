"""Batch report (one row per mesh, as report.csv and report.json) and the text progress bar."""

import csv
import json
import time

from ...core.atomic_files import atomic_open
from ...analysis.singular_curves import CURVE_TYPES

__all__ = ["STATUSES", "mesh_row", "failed_row", "write_report", "ProgressBar"]

#: failed: the error column says why; cancelled: not finished when the batch was interrupted.
#: The ``skipped`` column is true for rows taken from an earlier run (same input and settings).
STATUSES = ("ok", "failed", "cancelled")
_CURVE_COLUMNS = ["curves"] + [f"{t}_curves" for t in CURVE_TYPES] + ["junctions"]
_LEADING = ["input", "name", "status", "skipped", "error", "vertices", "tets", "energy"]
_TRAILING = _CURVE_COLUMNS + ["peak_rss_mib", "worker"]


def mesh_row(job, summary, skipped=False):
    """Report row of a solved mesh from its summary JSON (as written by the batch)."""
    batch = summary.get("batch", {})
    seconds = summary.get("seconds", {})
    row = {"input": str(job.path), "name": job.name, "status": "ok", "skipped": skipped, "error": "",
           "vertices": summary.get("vertices"), "tets": summary.get("tets"), "energy": summary.get("energy"),
           **{f"seconds_{k}": v for k, v in seconds.items()},
           "seconds_total": round(sum(seconds.values()), 4)}
    curves = summary.get("singularities", {})
    row.update({k: curves.get(k) for k in _CURVE_COLUMNS})
    # peak resident memory of the mesh's solver process (its ru_maxrss), interpreter included
    row.update({"peak_rss_mib": batch.get("peak_rss_mib"), "worker": batch.get("worker")})
    return row


def failed_row(job, error, status="failed", skipped=False, worker=None):
    """Report row of a mesh that has no result: ``error`` is the message."""
    return {"input": str(job.path), "name": job.name, "status": status, "skipped": skipped, "error": error,
            "worker": worker}


def _columns(rows):
    stages = []
    for row in rows:
        stages.extend(k for k in row if k.startswith("seconds_") and k != "seconds_total" and k not in stages)
    return _LEADING + stages + ["seconds_total"] + _TRAILING


def write_report(rows, out_dir, settings):
    """Write ``report.csv`` and ``report.json`` (rows in input order) into ``out_dir``, atomically."""
    columns = _columns(rows)
    with atomic_open(out_dir / "report.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k, "") for k in columns})
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}
    counts["skipped"] = sum(1 for r in rows if r.get("skipped"))
    with atomic_open(out_dir / "report.json", "w", encoding="utf-8") as fh:
        json.dump({"settings": settings, "counts": counts,
                   "meshes": [{k: row.get(k) for k in columns} for row in rows]}, fh, indent=2)
        fh.write("\n")


def _clock(seconds):
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class ProgressBar:
    """``[#####.....] 5/12 done, 1 failed | 0:42 elapsed, ETA 1:10`` on a text stream.

    The estimate divides the meshes still to compute by the rate of those computed so far in this
    run (meshes skipped as up to date do not count), so it includes the parallelism of the cluster.
    On a terminal the bar redraws in place; otherwise one line is printed per finished mesh.
    """

    def __init__(self, total, stream, width=30):
        self.total, self.stream, self.width = total, stream, width
        self.start = time.monotonic()
        self.done = self.failed = self.skipped = 0  # skipped: taken from an earlier run
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last_line = None

    def advance(self, row):
        self.done += 1
        self.failed += row["status"] == "failed"
        self.skipped += bool(row.get("skipped"))
        self.draw()

    def text(self):
        elapsed = time.monotonic() - self.start
        computed = self.done - self.skipped
        remaining = self.total - self.done
        eta = "--" if computed == 0 else _clock(elapsed / computed * remaining)
        filled = int(self.width * self.done / self.total) if self.total else self.width
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} done{failed} | "
                f"{_clock(elapsed)} elapsed, ETA {eta}")

    def draw(self, tick=False):
        """Print the bar; ``tick`` (a redraw between finished meshes) only prints on a terminal."""
        if tick and not self.tty:
            return
        line = self.text()
        if self.tty:
            self.stream.write("\r" + line)
        elif line != self._last_line:
            self.stream.write(line + "\n")
        self._last_line = line
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
