"""The work of one batch mesh, run inside a Dask worker: ``python -m solver_lib solve`` in a child process.

The child is the serial command itself, so a batch field is bit-identical to a serial one: a
solve inside the long-lived, multi-threaded worker process is not (small OpenBLAS products there
differed in the last bits from the same products in a fresh process). The child also gives an
exact per-mesh peak memory (its ``ru_maxrss``) and a time or memory limit that ends the mesh
without killing the worker.

The task receives the mesh's file contents and returns the outputs' contents, so workers need no
file system shared with the client. The client writes the files (atomically).
"""

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["solve_mesh"]

_POLL_SECONDS = 0.05


def _die_with_parent():
    """In the child, before exec: get SIGKILL when the worker dies (Linux), so no solve outlives it."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _rss_bytes(pid):
    try:
        import psutil

        return psutil.Process(pid).memory_info().rss
    except Exception:  # noqa: BLE001 - psutil missing or the child just exited
        return 0


def _worker_memory_limit():
    try:
        from distributed import get_worker

        return get_worker().memory_manager.memory_limit
    except (ImportError, ValueError, AttributeError):
        return None  # not inside a Dask worker (called directly)


def _run_child(cmd, cwd, stderr, time_limit, memory_limit):
    """Run ``cmd``; returns (exit code or None if stopped, reason it was stopped, peak RSS in MiB)."""
    root = str(Path(__file__).resolve().parents[3])  # the folder holding solver_lib
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    # Dask's nanny sets a 64 KiB malloc trim threshold for its workers; inherited, it makes glibc
    # return and re-fault numpy's large temporaries on every step (docs/benchmarks.md, "Batch").
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=stderr, preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    start = time.monotonic()
    reason = None
    try:
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time_limit is not None and time.monotonic() - start > time_limit:
                reason = f"time limit of {time_limit:g} s exceeded"
            elif memory_limit and _rss_bytes(proc.pid) > memory_limit:
                reason = f"memory limit of {memory_limit / 2**20:.0f} MiB exceeded"
            if reason:
                proc.kill()
                _, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(_POLL_SECONDS)
    except BaseException:  # the task was interrupted: leave no solver running
        proc.kill()
        os.wait4(proc.pid, 0)
        raise
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    kib = usage.ru_maxrss if sys.platform != "darwin" else usage.ru_maxrss / 1024  # macOS: bytes
    return (None if reason else proc.returncode), reason, round(kib / 1024, 1)


def _error_message(stderr_text, code, tmp, source):
    lines = [line for line in stderr_text.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error: ")]
    if errors:
        message = errors[-1][len("error: "):]
    elif lines:
        message = lines[-1]  # an uncaught exception: its last line names it
    else:
        message = f"the solver process exited with status {code}"
    return message.replace(str(tmp), source) if source is not None else message


def solve_mesh(files, primary, solve_args, *, time_limit=None, memory_limit=None, source=None):
    """Solve one mesh with ``python -m solver_lib solve``; called by the batch client through ``client.submit``.

    Parameters
    ----------
    files : dict
        {file name: bytes}, the files the mesh is read from.
    primary : str
        The name in ``files`` to load (the ``.node`` of a TetGen pair).
    solve_args : list of str
        The solve options, as on the ``solve`` command line.
    time_limit : float, optional
        Wall-clock seconds for the solve (including the solver process start).
    memory_limit : int, optional
        Bytes of resident memory for the solve; default the Dask worker's memory limit.
    source : str, optional
        The folder the files came from, named in error messages instead of the worker's copy.

    Returns
    -------
    dict
        ``worker`` (host:pid), ``peak_rss_mib`` (peak resident memory of the solver process) and
        either ``error`` (message) for a mesh that failed, or ``summary`` (the ``--summary`` JSON),
        ``npz`` (bytes) and ``curves_obj`` (text, or None without singular curves). Failures are
        returned, not raised: they are results of the batch, not faults of the worker.
    """
    import json

    if memory_limit is None:
        memory_limit = _worker_memory_limit()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    with tempfile.TemporaryDirectory(prefix="framefield-batch-") as tmp:
        tmp = Path(tmp)
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        out = {"npz": tmp / "field.npz", "summary": tmp / "summary.json", "curves": tmp / "curves.obj"}
        cmd = [sys.executable, "-m", "solver_lib", "solve", str(tmp / primary), *solve_args, "--quiet",
               "--out", str(out["npz"]), "--summary", str(out["summary"])]
        if "--no-singularities" not in solve_args:
            cmd += ["--curves-obj", str(out["curves"])]
        with open(tmp / "stderr.txt", "w+") as stderr:
            code, reason, peak = _run_child(cmd, tmp, stderr, time_limit, memory_limit)
            stderr.seek(0)
            stderr_text = stderr.read()
        result = {"worker": worker, "peak_rss_mib": peak}
        if reason is not None:
            return {**result, "error": reason}
        if code != 0:
            return {**result, "error": _error_message(stderr_text, code, tmp, source)}
        return {**result, "summary": json.loads(out["summary"].read_text(encoding="utf-8")),
                "npz": out["npz"].read_bytes(),
                "curves_obj": out["curves"].read_text(encoding="ascii") if out["curves"].exists() else None}
