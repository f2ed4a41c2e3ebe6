"""Run the worker (worker.py) in a child process and collect its result. No bpy here.

A job writes its input files and one request (:mod:`protocol`) into a fresh temporary directory,
starts ``sys.executable worker.py request.json`` with the parent's ``sys.path`` as PYTHONPATH (so
wheels installed for the extension are found), decodes the worker's messages on a reader thread
and, when the child exited with 0 after its Done message, reads the output npz with
``fieldio.load_npz``. :class:`SolveJob` and :class:`HexMeshJob` are the two kinds of
:class:`WorkerJob`. :class:`StageClock` turns the Progress messages into per-stage elapsed times
and progress for the UI.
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

from ..solver_lib import pipeline
from ..solver_lib.core.threads import ONE_BLAS_THREAD
from ..solver_lib.fieldio import load_npz
from . import protocol
from ..solver_lib.hexmesh.mesher import STAGE_NAMES

WORKER_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worker.py")

#: Stages that report one Progress message per iteration: the optimizer stages of the pipeline
#: (its initialization reports none). All but the refinement, which counts its own rounds, stop
#: at the run's iteration cap.
ITERATIVE_STAGES = tuple(name for name in pipeline.STAGES if name != "init")
UNCAPPED_STAGES = ("refine",)
#: Stages of the hex mesher, in order (progress is the share of stages started before).
HEX_STAGES = STAGE_NAMES


class WorkerError(RuntimeError):
    """The worker process failed (non-zero exit, crash, missing output, protocol mismatch)."""


def solver_parent_directory():
    """Directory holding the vendored ``solver_lib`` package (the add-on directory)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def child_environment():
    """Environment for the worker: the parent's sys.path prepended to PYTHONPATH, one BLAS thread
    (the CLI's results; ``solver_lib.core.threads``)."""
    env = {**os.environ, **ONE_BLAS_THREAD}
    paths = [p for p in sys.path if p and os.path.isdir(p)]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class StageClock:
    """Elapsed time and progress per stage from the worker's Progress messages (parent's clock).

    ``update(progress)`` takes one :class:`protocol.Progress`. Stages met again later (refinement
    runs MBO and RTR steps) add to their earlier time, like ``FieldResult.stage_seconds``.
    """

    def __init__(self, iteration_cap, clock=time.perf_counter):
        self.iteration_cap = max(1, int(iteration_cap))
        self.clock = clock
        self.started = clock()
        self.seconds = {}  # stage -> seconds of its finished spans
        self.current = None  # (stage, span start, iteration)

    def update(self, progress):
        stage = progress.stage
        if not stage or stage == "start":
            return
        now = self.clock()
        if self.current is None or self.current[0] != stage:
            self._close(now)
            self.current = (stage, now, 0)
        self.current = (stage, self.current[1], int(progress.iteration or 0))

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
        if self.current is None or self.current[0] not in ITERATIVE_STAGES or self.current[0] in UNCAPPED_STAGES:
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
            part += f" {iteration}" + ("" if name in UNCAPPED_STAGES else f"/{self.iteration_cap}")
        return f"{part}, {self.stage_seconds(name):.1f} s (total {total:.0f} s)"


def describe_exit(code, stage):
    """Reason for a worker that died without sending its Error message."""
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
    """One worker run in a child process: start, messages, cancel, clean up.

    A kind of job (:class:`SolveJob`, :class:`HexMeshJob`) writes its input files and returns
    its request in ``_request()``, and reads its output in ``_read_output(path)``. ``warnings``
    collects the worker's Warning texts, ``done`` is its Done message, ``clock`` times the stages.
    ``worker_command`` is the script (and arguments) run before the request file; tests replace
    it to inject failures.
    """

    worker_command = (WORKER_SCRIPT,)
    output_name = None

    def __init__(self, *, iteration_cap=1, python=None):
        self.warnings = []
        self.done = None
        self.error = None  # the worker's Error message, or a ProtocolError of its messages
        self.clock = StageClock(iteration_cap)
        self.python = python or sys.executable
        self.temp_dir = None
        self.process = None
        self._messages = queue.Queue()
        self._stderr = []
        self._threads = []
        self.last_progress = None

    def path(self, name):
        return os.path.join(self.temp_dir, name)

    def start(self):
        self.temp_dir = tempfile.mkdtemp(prefix="framefield_")
        try:
            request_path = self.path("request.json")
            protocol.write_request(request_path, self._request())
            command = [self.python, *self.worker_command, request_path]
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

    def _read_stdout(self):
        for line in self.process.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                self._messages.put(protocol.decode(line))
            except protocol.ProtocolError as exc:
                self._messages.put(exc)

    def _read_stderr(self):
        for line in self.process.stderr:
            self._stderr.append(line.rstrip("\n"))

    def poll(self, timeout=0.0):
        """Messages (:mod:`protocol`) received since the last call; waits up to timeout for one.

        A line that is no message of this protocol version fails the job: it is killed, and
        :meth:`collect` raises WorkerError with the reason.
        """
        messages = []
        try:
            messages.append(self._messages.get(timeout=timeout) if timeout > 0 else self._messages.get_nowait())
            while True:
                messages.append(self._messages.get_nowait())
        except queue.Empty:
            pass
        received = []
        for message in messages:
            if isinstance(message, protocol.ProtocolError):
                if self.error is None:
                    self.error = message
                if self.process.poll() is None:
                    self.process.kill()
                continue
            received.append(message)
            if isinstance(message, protocol.Warning):
                self.warnings.append(message.text)
            elif isinstance(message, protocol.Done):
                self.done = message
            elif isinstance(message, protocol.Error):
                self.error = self.error or message
            elif isinstance(message, protocol.Progress):
                self.last_progress = message
                self.clock.update(message)
        return received

    @property
    def finished(self):
        """True once the child exited and both pipes were drained."""
        if self.process is None or self.process.poll() is None:
            return False
        return all(not t.is_alive() for t in self._threads) and self._messages.empty()

    def error_message(self):
        """One-line reason for a failure: the worker's Error message, a protocol error, or how it died."""
        if self.error is not None:
            return str(self.error)
        code = self.process.returncode if self.process else None
        stage = self.last_progress.stage if self.last_progress else None
        return describe_exit(code, stage)

    def collect(self):
        """The job's output (see the kind's ``_read_output``) plus ``stage_seconds``, ``seconds``
        and ``warnings``. Raises WorkerError on failure."""
        for t in self._threads:
            t.join(timeout=5)
        self.poll()
        if self.process.returncode != 0 or self.error is not None:
            raise WorkerError(f"solver failed: {self.error_message()}")
        output = self.path(self.output_name)
        if not os.path.exists(output) or self.done is None:
            raise WorkerError("solver exited without writing its result")
        result = self._read_output(output)
        result["stage_seconds"] = dict(self.done.stage_seconds)
        result["seconds"] = float(self.done.seconds)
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

    def _request(self):
        raise NotImplementedError

    def _read_output(self, path):
        return load_npz(path)


class SolveJob(WorkerJob):
    """One field computation.

    vertices (n, 3) float, triangles (m, 3) int: the surface in world space; options: a validated
    ``SolveOptions``; tet_mesh: optional (vertices (n, 3), tets (m, 4)) of an earlier result to
    solve on instead of tetrahedralizing the surface. ``collect()`` gives the field's arrays
    (``fieldio.save_npz``). ``surface_key`` (``compute.surface_key``) is stored with the result.
    """

    output_name = "field.npz"

    def __init__(self, vertices, triangles, options, tet_mesh=None, python=None):
        super().__init__(iteration_cap=options.max_iterations, python=python)
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int32)
        self.options = options
        self.tet_mesh = tet_mesh
        self.surface_key = ""

    def _request(self):
        np.savez(self.path("input.npz"), vertices=self.vertices, triangles=self.triangles)
        tet_mesh = None
        if self.tet_mesh is not None:
            tet_mesh = self.path("tet_mesh.npz")
            np.savez(tet_mesh, vertices=np.asarray(self.tet_mesh[0], dtype=np.float64),
                     tets=np.asarray(self.tet_mesh[1], dtype=np.int64))
        return protocol.SolveRequest(solver=solver_parent_directory(), input=self.path("input.npz"),
                                     output=self.path(self.output_name), options=self.options.to_dict(),
                                     tet_mesh=tet_mesh)


class HexMeshJob(WorkerJob):
    """One hex meshing run.

    vertices (n, 3), tets (m, 4), rotations (n, 3, 3): the field arrays of a result; options: a
    validated ``HexOptions``. ``collect()`` gives vertices (k, 3), hexes (h, 8), scaled_jacobian
    (h, 8) and ``report`` (the mesher's report dict).
    """

    output_name = "hexes.npz"

    def __init__(self, vertices, tets, rotations, options, python=None):
        super().__init__(python=python)
        self.field = {"vertices": np.asarray(vertices, dtype=np.float64), "tets": np.asarray(tets, dtype=np.int64),
                      "rotations": np.asarray(rotations, dtype=np.float64)}
        self.options = options

    def _request(self):
        np.savez(self.path("field.npz"), **self.field)
        return protocol.HexRequest(solver=solver_parent_directory(), field=self.path("field.npz"),
                                   output=self.path(self.output_name), options=self.options.to_dict())

    def _read_output(self, path):
        result = load_npz(path)
        result["report"] = json.loads(str(result.pop("report_json")))
        return result
