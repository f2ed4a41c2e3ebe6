"""Run the solver worker (worker.py) in a child process and collect its result. No bpy here.

The parent writes the surface to ``input.npz`` in a fresh temporary directory, starts
``sys.executable worker.py ...`` with the parent's ``sys.path`` as PYTHONPATH (so wheels
installed for the extension are found), reads the JSON progress lines from the child's stdout
on a reader thread and, when the child exited with 0, loads ``field.npz`` (written by
``fieldio.save_npz``). :class:`StageClock` turns the progress lines into per-stage elapsed
times and progress for the UI.
"""

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from ..solver_lib import options as solver_options
from ..solver_lib.hexmesh.mesher import STAGE_NAMES

WORKER_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worker.py")

#: Stages that report one progress line per iteration (their iteration cap is the run's).
ITERATIVE_STAGES = ("mbo", "mmbo", "hybrid", "rtr", "refine", "ray")
#: Stages of the hex mesher, in order (progress is the share of stages started before).
HEX_STAGES = STAGE_NAMES
#: solver options a WorkerJob fills in when the caller leaves them out
DEFAULT_OPTIONS = {
    "variety": solver_options.DEFAULT_VARIETY, "method": solver_options.DEFAULT_METHOD,
    "seed": solver_options.DEFAULT_SEED, "tet_size": solver_options.DEFAULT_TET_SIZE,
    "max_iterations": solver_options.DEFAULT_MAX_ITERATIONS, "refine": solver_options.DEFAULT_REFINE,
}


class WorkerError(RuntimeError):
    """The worker process failed (non-zero exit, crash, missing output)."""


def solver_parent_directory():
    """Directory holding the vendored ``solver_lib`` package (the add-on directory)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def child_environment():
    """Environment for the worker: the parent's sys.path prepended to PYTHONPATH."""
    env = dict(os.environ)
    paths = [p for p in sys.path if p and os.path.isdir(p)]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class StageClock:
    """Elapsed time and progress per stage from the worker's progress lines (parent's clock).

    ``update(message)`` takes one progress dict. Stages met again later (refinement runs MBO
    and RTR steps) add to their earlier time, like ``FieldResult.stage_seconds``.
    """

    def __init__(self, iteration_cap, clock=time.perf_counter):
        self.iteration_cap = max(1, int(iteration_cap))
        self.clock = clock
        self.started = clock()
        self.seconds = {}  # stage -> seconds of its finished spans
        self.current = None  # (stage, span start, iteration)

    def update(self, message):
        stage = message.get("stage")
        if not stage or stage in ("start", "log"):
            return
        now = self.clock()
        if self.current is None or self.current[0] != stage:
            self._close(now)
            self.current = (stage, now, 0)
        self.current = (stage, self.current[1], int(message.get("iteration") or 0))

    def _close(self, now):
        if self.current is not None:
            name, since, _ = self.current
            self.seconds[name] = self.seconds.get(name, 0.0) + now - since

    def stage_seconds(self, stage):
        total = self.seconds.get(stage, 0.0)
        if self.current is not None and self.current[0] == stage:
            total += self.clock() - self.current[1]
        return total

    def fraction(self):
        """Progress in [0, 1] of the current stage (of the hex run), or None if not known."""
        if self.current is not None and self.current[0] in HEX_STAGES:
            return HEX_STAGES.index(self.current[0]) / len(HEX_STAGES)
        if self.current is None or self.current[0] not in ITERATIVE_STAGES or self.current[0] == "refine":
            return None
        return min(1.0, self.current[2] / self.iteration_cap)

    def text(self):
        """One line: current stage, its iteration and elapsed time, and the total."""
        total = self.clock() - self.started
        if self.current is None:
            return f"starting solver ({total:.0f} s)"
        name, _, iteration = self.current
        part = name
        if name in ITERATIVE_STAGES:
            part += f" {iteration}" + ("" if name == "refine" else f"/{self.iteration_cap}")
        return f"{part}, {self.stage_seconds(name):.1f} s (total {total:.0f} s)"


def describe_exit(code, stage):
    """Reason for a worker that died without writing its own error line."""
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        if stage == "tetrahedralize":
            return (f"the tetrahedralizer (fTetWild) crashed ({name}); try a larger Tet Size, or "
                    "Make Solid to remesh the surface first")
        if name == "SIGKILL":
            return f"the solver process was killed during '{stage or 'start'}' (out of memory?)"
        return f"the solver process crashed ({name}) during '{stage or 'start'}'"
    return f"the solver process exited with code {code} during '{stage or 'start'}'"


class WorkerJob:
    """One solver run in a child process.

    vertices (n,3) float, triangles (m,3) int: surface in world space.
    options: dict with any of variety, method, seed, tet_size, max_iterations, refine (the
    others from DEFAULT_OPTIONS) and max_tets (the tet budget; default: the solver's). The
    worker checks the names (an unknown one fails the job with the solver's message).
    tet_mesh: optional (vertices (n,3), tets (m,4)) of an earlier result to solve on instead of
    tetrahedralizing the surface.
    ``warnings`` collects the worker's MeshWarning texts, ``clock`` times the stages.
    """

    def __init__(self, vertices, triangles, options, tet_mesh=None, python=None):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int32)
        self.options = dict(DEFAULT_OPTIONS, **options)
        self.tet_mesh = tet_mesh
        self.warnings = []
        self.done = None  # the worker's final {"done": ...} line
        self.clock = StageClock(self.options["max_iterations"])
        self.python = python or sys.executable
        self.temp_dir = None
        self.process = None
        self._lines = queue.Queue()
        self._stderr = []
        self._threads = []
        self.last_progress = None
        self.surface_key = ""  # compute.surface_key of the input, stored with the result

    # -- lifecycle -----------------------------------------------------------------------
    output_name = "field.npz"

    def _arguments(self):
        """Worker arguments after --solver-parent; writes the input files into temp_dir."""
        input_path = self.path("input.npz")
        np.savez(input_path, vertices=self.vertices, triangles=self.triangles)
        o = self.options
        arguments = [
            "--input", input_path, "--field", self.path(self.output_name),
            "--variety", str(o["variety"]), "--method", str(o["method"]),
            "--seed", str(int(o["seed"])), "--tet-size", repr(float(o["tet_size"])),
            "--max-iterations", str(int(o["max_iterations"])),
        ] + ([] if o["refine"] else ["--no-refine"])
        if o.get("max_tets") is not None:
            arguments += ["--max-tets", str(int(o["max_tets"]))]
        if self.tet_mesh is not None:
            np.savez(self.path("tet_mesh.npz"), vertices=np.asarray(self.tet_mesh[0], dtype=np.float64),
                     tets=np.asarray(self.tet_mesh[1], dtype=np.int64))
            arguments += ["--tet-mesh", self.path("tet_mesh.npz")]
        return arguments

    def start(self):
        self.temp_dir = tempfile.mkdtemp(prefix="framefield_")
        try:
            command = [self.python, WORKER_SCRIPT, "--solver-parent", solver_parent_directory()]
            command += self._arguments()
            self.process = subprocess.Popen(
                command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                text=True, env=child_environment(), cwd=self.temp_dir)
        except OSError as exc:
            self.cleanup()
            raise WorkerError(f"could not start the solver process: {exc}") from exc
        self._threads = [
            threading.Thread(target=self._read_stdout, daemon=True),
            threading.Thread(target=self._read_stderr, daemon=True),
        ]
        for t in self._threads:
            t.start()
        return self

    def path(self, name):
        return os.path.join(self.temp_dir, name)

    def _read_stdout(self):
        for line in self.process.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                self._lines.put(json.loads(line))
            except json.JSONDecodeError:
                self._lines.put({"stage": "log", "message": line})

    def _read_stderr(self):
        for line in self.process.stderr:
            self._stderr.append(line.rstrip("\n"))

    def poll(self, timeout=0.0):
        """Progress messages (dicts) received since the last call; waits up to timeout for one."""
        messages = []
        try:
            messages.append(self._lines.get(timeout=timeout) if timeout > 0 else self._lines.get_nowait())
            while True:
                messages.append(self._lines.get_nowait())
        except queue.Empty:
            pass
        for message in messages:
            if "warning" in message:
                self.warnings.append(str(message["warning"]))
            elif message.get("done"):
                self.done = message
            elif "stage" in message and message.get("stage") != "log":
                self.last_progress = message
                self.clock.update(message)
        return messages

    @property
    def finished(self):
        """True once the child exited and both pipes were drained."""
        if self.process is None or self.process.poll() is None:
            return False
        return all(not t.is_alive() for t in self._threads) and self._lines.empty()

    def error_message(self):
        """One-line reason for a failure, from the worker's stderr."""
        for line in reversed(self._stderr):
            if line.startswith("FRAMEFIELD_WORKER_ERROR:"):
                return line[len("FRAMEFIELD_WORKER_ERROR:"):].strip()
        code = self.process.returncode if self.process else None
        stage = self.last_progress.get("stage") if self.last_progress else None
        return describe_exit(code, stage)

    def collect(self):
        """Arrays of the output npz (field.npz: fieldio.save_npz) plus stage_seconds, seconds and warnings.

        Raises WorkerError on failure.
        """
        for t in self._threads:
            t.join(timeout=5)
        self.poll()
        code = self.process.returncode
        if code != 0:
            raise WorkerError(f"solver failed: {self.error_message()}")
        output = self.path(self.output_name)
        if not os.path.exists(output) or self.done is None:
            raise WorkerError("solver exited without writing its result")
        with np.load(output, allow_pickle=False) as data:
            result = {k: data[k] for k in data.files}
        result["stage_seconds"] = dict(self.done.get("stage_seconds", {}))
        result["seconds"] = float(self.done.get("seconds", float("nan")))
        result["warnings"] = list(self.warnings)
        return result

    def cancel(self):
        """Kill the child (if running), wait for it and delete the temporary files."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        for t in self._threads:
            t.join(timeout=2)
        self.cleanup()

    def cleanup(self):
        if self.process is not None:
            for stream in (self.process.stdout, self.process.stderr):
                if stream is not None:
                    try:
                        stream.close()
                    except OSError:
                        pass
        if self.temp_dir and os.path.isdir(self.temp_dir):
            shutil.rmtree(self.temp_dir, ignore_errors=True)
        self.temp_dir = None


class HexMeshJob(WorkerJob):
    """One hex meshing run (``worker.py --hexmesh-field``) in a child process.

    vertices (n,3), tets (m,4), rotations (n,3,3): the field arrays of a result; hex_size: the
    target hex edge length. ``collect()`` gives vertices (k,3), hexes (h,8), scaled_jacobian
    (h,8) and ``report`` (the mesher's report dict).
    """

    output_name = "hexes.npz"

    def __init__(self, vertices, tets, rotations, hex_size, python=None):
        super().__init__(np.zeros((0, 3)), np.zeros((0, 3)), {"max_iterations": 1}, python=python)
        self.field = {"vertices": np.asarray(vertices, dtype=np.float64), "tets": np.asarray(tets, dtype=np.int64),
                      "rotations": np.asarray(rotations, dtype=np.float64)}
        self.hex_size = float(hex_size)

    def _arguments(self):
        field_path = self.path("field.npz")
        np.savez(field_path, **self.field)
        return ["--hexmesh-field", field_path, "--hex-size", repr(self.hex_size),
                "--output", self.path(self.output_name)]

    def collect(self):
        result = super().collect()
        result["report"] = json.loads(str(result.pop("report_json")))
        return result
