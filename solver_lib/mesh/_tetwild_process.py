"""fTetWild (pytetwild) in a child process, so that its crashes and signals become messages.

fTetWild installs its own signal handlers: Ctrl-C ends the whole process at once (no
KeyboardInterrupt), and some inputs crash it natively. In a child process both end only the
child; the parent turns that into an exception and always removes the scratch directory where
the child and fTetWild write their files.

The child is this file run as a script by the same interpreter (not multiprocessing, which would
re-run the caller's main script); it imports only numpy and pytetwild.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

__all__ = ["run_tetwild", "TetwildCrash", "SCRATCH_PREFIX"]

SCRATCH_PREFIX = "framefield-tetwild-"
_PARENT_POLL_SECONDS = 0.5
_EXIT_ERROR, _EXIT_MEMORY = 3, 4


class TetwildCrash(ValueError):
    """fTetWild ended without a result (a native crash or a kill)."""


def _signal_name(code):
    try:
        return signal.Signals(code).name
    except ValueError:
        return f"signal {code}"


def run_tetwild(vertices, triangles, **options):
    """``pytetwild.tetrahedralize(vertices, triangles, **options)`` in a child process.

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
    scratch = tempfile.mkdtemp(prefix=SCRATCH_PREFIX)
    process = None
    try:
        np.savez(os.path.join(scratch, "input.npz"), vertices=np.ascontiguousarray(vertices, dtype=np.float64),
                 triangles=np.ascontiguousarray(triangles, dtype=np.int32))
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
        process = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), str(os.getpid()), json.dumps(options)],
            cwd=scratch, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, stderr = process.communicate()
        code = process.returncode
        if code == 0:
            with np.load(os.path.join(scratch, "output.npz")) as out:
                return np.asarray(out["vertices"], dtype=np.float64), np.asarray(out["tets"], dtype=np.int64)
    finally:
        if process is not None and process.poll() is None:
            process.kill()
            process.wait()
        shutil.rmtree(scratch, ignore_errors=True)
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
        import pytetwild

        with np.load("input.npz") as data:
            vertices, triangles = data["vertices"], data["triangles"]
        out_vertices, out_tets = pytetwild.tetrahedralize(vertices, triangles, quiet=True, **options)
        np.savez("output.npz", vertices=np.asarray(out_vertices, dtype=np.float64),
                 tets=np.asarray(out_tets, dtype=np.int64))
    except MemoryError as exc:
        sys.stderr.write(f"{exc}\n")
        return _EXIT_MEMORY
    except Exception as exc:  # noqa: BLE001 - any failure is reported to the parent as one line
        sys.stderr.write(f"{type(exc).__name__}: {exc}\n")
        return _EXIT_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(int(sys.argv[1]), json.loads(sys.argv[2])))
