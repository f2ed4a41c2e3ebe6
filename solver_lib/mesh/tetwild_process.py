"""fTetWild (pytetwild) in a child process, so that its crashes and signals become messages.

fTetWild installs its own signal handlers: Ctrl-C ends the whole process at once (no
KeyboardInterrupt), and some inputs crash it natively. In a child process both end only the
child; the parent turns that into an exception and always removes the scratch directory where
the child and fTetWild write their files.

The child is this file run as a script by the same interpreter (not multiprocessing, which would
re-run the caller's main script); it imports only numpy and pytetwild, and can be started before
its input is ready (:func:`prestart`), so that this overlaps the caller's own work: it then waits
for its options on stdin.
"""

import atexit
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time


__all__ = ["run_tetwild", "prestart", "discard_prestarted", "TetwildProcess", "TetwildCrash", "SCRATCH_PREFIX"]

SCRATCH_PREFIX = "framefield-tetwild-"
_PARENT_POLL_SECONDS = 0.5
_EXIT_ERROR, _EXIT_MEMORY = 3, 4
#: the child's second argument: its job (pytetwild's options) comes on stdin
_OPTIONS_ON_STDIN = "-"


class TetwildCrash(ValueError):
    """fTetWild ended without a result (a native crash or a kill)."""


def _signal_name(code):
    try:
        return signal.Signals(code).name
    except ValueError:
        return f"signal {code}"


class TetwildProcess:
    """One fTetWild child process, started at once: its interpreter and pytetwild load (about
    0.5 CPU s) while the caller still prepares the surface; :meth:`run` then hands it the job.

    Use it once, as a context manager (or call :meth:`close`): the child is killed if still
    running and its scratch directory (in ``directory``, default the temporary directory) removed.
    """

    def __init__(self, *, directory=None):
        self.scratch = tempfile.mkdtemp(prefix=SCRATCH_PREFIX, dir=directory)
        try:
            env = dict(os.environ)
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
            self.process = subprocess.Popen(
                [sys.executable, os.path.abspath(__file__), str(os.getpid()), _OPTIONS_ON_STDIN],
                cwd=self.scratch, env=env, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        except BaseException:
            shutil.rmtree(self.scratch, ignore_errors=True)
            raise

    def alive(self):
        return self.process.poll() is None

    def run(self, vertices, triangles, **options):
        """:func:`run_tetwild` in this child: (vertices (p, 3) float64, tets (m, 4) int64)."""
        import numpy as np

        np.savez(os.path.join(self.scratch, "input.npz"), vertices=np.ascontiguousarray(vertices, dtype=np.float64),
                 triangles=np.ascontiguousarray(triangles, dtype=np.int32))
        try:
            self.process.stdin.write(json.dumps(options).encode() + b"\n")
            self.process.stdin.close()
        except (BrokenPipeError, OSError):
            pass  # the child is gone: its exit status says why
        stderr = self.process.stderr.read()
        code = self.process.wait()
        if code == 0:
            with np.load(os.path.join(self.scratch, "output.npz")) as out:
                return np.asarray(out["vertices"], dtype=np.float64), np.asarray(out["tets"], dtype=np.int64)
        text = stderr.decode(errors="replace").strip().splitlines()
        last = text[-1] if text else ""
        if code == _EXIT_MEMORY:
            raise MemoryError(last)
        if code == _EXIT_ERROR:
            raise ValueError(f"fTetWild failed: {last}")
        if code == 130 or code == -signal.SIGINT:
            raise KeyboardInterrupt
        how = f"was killed by {_signal_name(-code)}" if code < 0 else f"exited with status {code}"
        raise TetwildCrash(f"fTetWild {how} without a result")

    def close(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        for stream in (self.process.stdin, self.process.stderr):
            if stream is not None and not stream.closed:
                stream.close()
        shutil.rmtree(self.scratch, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_prestarted = None
_prestarted_lock = threading.Lock()


def prestart(*, directory=None):
    """Start the child of this process's next :func:`run_tetwild` now (kept if one is waiting);
    its scratch directory goes into ``directory`` (default the temporary directory)."""
    global _prestarted
    with _prestarted_lock:
        if _prestarted is not None and not _prestarted.alive():
            _prestarted.close()
            _prestarted = None
        if _prestarted is None:
            _prestarted = TetwildProcess(directory=directory)


def discard_prestarted():
    """End the child :func:`prestart` started, if no :func:`run_tetwild` took it."""
    global _prestarted
    with _prestarted_lock:
        process, _prestarted = _prestarted, None
    if process is not None:
        process.close()


# a child prestarted for a run that never came (a worker refusing its surface) ends with us
atexit.register(discard_prestarted)


def _take_prestarted():
    global _prestarted
    with _prestarted_lock:
        process, _prestarted = _prestarted, None
    return process if process is not None else TetwildProcess()


def run_tetwild(vertices, triangles, **options):
    """``pytetwild.tetrahedralize(vertices, triangles, **options)`` in a child process (the one
    :func:`prestart` started, else a new one).

    Parameters
    ----------
    vertices : (n, 3) float64
    triangles : (k, 3) int
    **options : JSON-able keyword arguments for pytetwild (``edge_length_fac``, ``epsilon``, ...)

    Returns
    -------
    vertices (p, 3) float64, tets (m, 4) int64

    Raises TetwildCrash (a ValueError) when the child dies without a result, MemoryError when
    fTetWild runs out of memory, KeyboardInterrupt when interrupted (the child is killed), and
    ValueError for any other fTetWild error. The scratch directory is removed in every case.
    """
    with _take_prestarted() as process:
        return process.run(vertices, triangles, **options)


def _exit_when_orphaned(parent_pid):
    """End the child when its parent is gone (a killed worker): nobody would read the result."""
    while True:
        time.sleep(_PARENT_POLL_SECONDS)
        if os.getppid() != parent_pid:
            os._exit(1)


def _die_with_parent(parent_pid):
    # On Linux the kernel sends SIGKILL the moment the parent dies (PR_SET_PDEATHSIG); the thread
    # is the portable fallback, checking twice a second.
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), daemon=True).start()


def _child_main(parent_pid, options):
    _die_with_parent(parent_pid)
    try:
        import numpy as np
        import pytetwild

        if options == _OPTIONS_ON_STDIN:
            line = sys.stdin.readline()
            if not line:
                return 0  # the parent closed without a job
            options = line
        options = json.loads(options)
        with np.load("input.npz") as data:
            vertices, triangles = data["vertices"], data["triangles"]
        out_vertices, out_tets = pytetwild.tetrahedralize(vertices, triangles, quiet=True, **options)
        np.savez("output.npz", vertices=np.asarray(out_vertices, dtype=np.float64),
                 tets=np.asarray(out_tets, dtype=np.int64))
    except KeyboardInterrupt:
        return 130
    except MemoryError as exc:
        sys.stderr.write(f"{exc}\n")
        return _EXIT_MEMORY
    except Exception as exc:  # noqa: BLE001 - any failure is reported to the parent as one line
        sys.stderr.write(f"{type(exc).__name__}: {exc}\n")
        return _EXIT_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(int(sys.argv[1]), sys.argv[2]))
