"""Run the solver worker (worker.py) in a child process and collect its result. No bpy here.

The parent writes the surface to ``input.npz`` in a fresh temporary directory, starts
``sys.executable worker.py ...`` with the parent's ``sys.path`` as PYTHONPATH (so wheels
installed for the extension are found), reads the JSON progress lines from the child's stdout
on a reader thread and, when the child exited with 0, loads ``output.npz``.
"""

import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading

import numpy as np

WORKER_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worker.py")


class WorkerError(RuntimeError):
    """The worker process failed (non-zero exit, crash, missing output)."""


def solver_parent_directory():
    """Directory holding the vendored ``solver_lib`` package (the add-on directory)."""
    return os.path.dirname(os.path.abspath(__file__))


def child_environment():
    """Environment for the worker: the parent's sys.path prepended to PYTHONPATH."""
    env = dict(os.environ)
    paths = [p for p in sys.path if p and os.path.isdir(p)]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class WorkerJob:
    """One solver run in a child process.

    vertices (n,3) float, triangles (m,3) int: closed surface in world space.
    options: dict with variety, method, seed, edge_length_fac, max_iterations and optionally
    refine (default True) and tet_mesh_npz (an earlier field npz whose tet mesh is reused; it
    is copied into the job's directory, so clearing the earlier result cannot pull it away).
    """

    def __init__(self, vertices, triangles, options, python=None):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int32)
        self.options = dict(options)
        self.python = python or sys.executable
        self.temp_dir = None
        self.process = None
        self._lines = queue.Queue()
        self._stderr = []
        self._threads = []
        self.last_progress = None
        self.surface_key = ""  # compute.surface_key of the input, stored with the result

    # -- lifecycle -----------------------------------------------------------------------
    def start(self):
        self.temp_dir = tempfile.mkdtemp(prefix="framefield_")
        input_path = self.path("input.npz")
        np.savez(input_path, vertices=self.vertices, triangles=self.triangles)
        o = self.options
        command = [
            self.python, WORKER_SCRIPT,
            "--solver-parent", solver_parent_directory(),
            "--input", input_path, "--output", self.path("output.npz"),
            "--field", self.path("field.npz"),
            "--variety", str(o["variety"]), "--method", str(o["method"]),
            "--seed", str(int(o["seed"])), "--edge-length-fac", repr(float(o["edge_length_fac"])),
            "--max-iterations", str(int(o["max_iterations"])),
        ] + ([] if o.get("refine", True) else ["--no-refine"])
        try:
            if o.get("tet_mesh_npz"):
                shutil.copyfile(o["tet_mesh_npz"], self.path("tet_mesh.npz"))
                command += ["--tet-mesh", self.path("tet_mesh.npz")]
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
        progress = [m for m in messages if "stage" in m and m.get("stage") != "log"]
        if progress:
            self.last_progress = progress[-1]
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
        tail = [line for line in self._stderr if line.strip()]
        code = self.process.returncode if self.process else None
        return tail[-1].strip() if tail else f"solver process exited with code {code}"

    def collect(self):
        """Dict of arrays from output.npz plus the path of field.npz; raises WorkerError on failure."""
        for t in self._threads:
            t.join(timeout=5)
        code = self.process.returncode
        if code != 0:
            raise WorkerError(f"solver failed (exit code {code}): {self.error_message()}")
        output = self.path("output.npz")
        if not os.path.exists(output):
            raise WorkerError("solver exited without writing its result")
        with np.load(output, allow_pickle=False) as data:
            result = {k: data[k] for k in data.files}
        result["field_npz_path"] = self.path("field.npz")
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
