"""Batch runs: ``python -m solver_lib batch INPUTS... --out-dir DIR`` on Dask.

Every mesh is one Dask task (``task.solve_mesh``: the serial ``solve`` command in a child process)
on a ``LocalCluster`` of single-threaded worker processes, or on an existing cluster
(``--scheduler``). The client sends each task the mesh's bytes and writes the outputs it returns,
atomically, so workers need no shared file system.
A failed, killed or timed-out mesh becomes a failed row of the report; the batch goes on.
Dask is needed by this command only (requirements-cli.txt), never by the solver or the add-on.
"""

import contextlib
import json
import os
import sys
from pathlib import Path

from ...core.atomic_files import atomic_open
from ...core.threads import ONE_BLAS_THREAD
from ...options import CLI, SolveOptions
from ..arguments import (EXIT_BAD_INPUT, EXIT_INTERRUPTED, add_solve_options, exit_status, option_flags,
                         solve_options)
from .inputs import discover, earlier_outcome
from .report import ProgressBar, failed_row, mesh_row, write_report
from .task import solve_mesh

__all__ = ["add_batch_parser", "run_command", "run_batch"]

#: set before the worker processes start: one BLAS thread per single-threaded worker (no
#: oversubscription, and the results of a serial run; :mod:`core.threads`); malloc trimming as Dask sets it
WORKER_ENV = {**ONE_BLAS_THREAD, "MALLOC_TRIM_THRESHOLD_": "65536"}


def add_batch_parser(subparsers):
    """Register the ``batch`` command (same solve options as ``solve``) on ``subparsers``."""
    p = subparsers.add_parser(
        "batch", help="compute frame fields for many meshes on a Dask cluster, with a report",
        description="Solve every mesh named by INPUTS; write NAME.npz, NAME.json, NAME.curves.obj per mesh "
                    "and report.csv / report.json into --out-dir. Exit status 0 when every mesh succeeded "
                    "(or was up to date), 1 when some failed, 2 for bad arguments, 130 when interrupted.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="mesh file, folder (searched recursively) or quoted glob pattern ('data/**/*.mesh')")
    p.add_argument("--out-dir", required=True, help="folder for the outputs and the report (created if missing)")
    add_solve_options(p)
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT); "
                                       "default: a local cluster on this machine")
    p.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--memory-limit",
                   help="memory per local worker, e.g. 4GB (default: the machine's memory divided by the "
                        "workers); a mesh whose solve exceeds it fails")
    p.add_argument("--time-limit", type=float,
                   help="wall-clock seconds per mesh (including its solver process start) after which it fails")
    p.add_argument("--force", action="store_true",
                   help="recompute meshes whose outputs exist and match the input and options")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_command(args):
    """Run the parsed ``batch`` command; returns the exit status."""
    try:
        settings = batch_settings(args)
        if args.scheduler and (args.workers is not None or args.memory_limit is not None):
            raise ValueError("--workers and --memory-limit configure the local cluster; with --scheduler "
                             "set them when starting the workers (dask worker --nworkers, --memory-limit)")
        rows = run_batch(args.inputs, args.out_dir, settings, scheduler=args.scheduler, n_workers=args.workers,
                         memory_limit=args.memory_limit, time_limit=args.time_limit, force=args.force,
                         stream=None if args.quiet else sys.stderr)
    except ImportError as exc:
        print(f"error: the batch command needs Dask ({exc}); install requirements-cli.txt", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, OSError, KeyboardInterrupt) as exc:
        return exit_status(exc, interrupted=f"\ninterrupted; the report of what finished: "
                                            f"{Path(args.out_dir) / 'report.csv'}")
    statuses = [r["status"] for r in rows]
    counts = ", ".join(f"{statuses.count(s)} {s}" for s in ("ok", "failed", "cancelled") if statuses.count(s))
    skipped = sum(1 for r in rows if r["skipped"])
    skipped = f" ({skipped} up to date from an earlier run)" if skipped else ""
    print(f"{len(rows)} meshes: {counts}{skipped}; report: {Path(args.out_dir) / 'report.csv'}", file=sys.stderr)
    if "cancelled" in statuses:
        return EXIT_INTERRUPTED
    return 1 if "failed" in statuses else 0


def _check_out_dir(out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = out_dir / ".framefield-write-test"
    with atomic_open(probe, "w") as fh:
        fh.write("")
    probe.unlink()


def batch_settings(args):
    """The settings of parsed ``add_solve_options`` flags, as stored in every summary: the
    :class:`options.SolveOptions` the command line offers, by name."""
    return solve_options(args).to_dict(CLI)


def solve_args(settings):
    """``solve`` command-line flags for ``settings`` (see :func:`batch_settings`)."""
    unknown = sorted(set(settings) - {option.name for option in SolveOptions.offered(CLI)})
    if unknown:
        raise ValueError(f"the batch cannot pass these solve options on: {', '.join(unknown)}")
    return option_flags(SolveOptions.from_dict(settings))


def _check_limits(n_workers, memory_limit, time_limit):
    if n_workers is not None and n_workers < 1:
        raise ValueError(f"--workers must be at least 1, got {n_workers}")
    if time_limit is not None and not time_limit > 0:
        raise ValueError(f"--time-limit must be positive, got {time_limit}")
    if memory_limit is not None:
        from dask.utils import parse_bytes

        try:
            if parse_bytes(memory_limit) <= 0:
                raise ValueError
        except ValueError:
            raise ValueError(f"--memory-limit must be a positive size such as 4GB, got {memory_limit!r}") from None
        return parse_bytes(memory_limit)
    return None


@contextlib.contextmanager
def _dask_client(scheduler, n_workers, memory_limit):
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="20s") as client:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise ValueError(f"no worker joined the scheduler {scheduler} within 60 s") from None
            yield client
        return
    # 0 allowed failures: a worker that dies while solving a mesh fails that mesh instead of being
    # retried on the next workers; saturation 1.0: a worker holds only the task it runs, so no
    # queued mesh goes down with it
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.nanny.pre-spawn-environ": WORKER_ENV}):
        cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               memory_limit=memory_limit or "auto", env=WORKER_ENV, dashboard_address=None)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close(timeout=30)


def _version_warning(client):
    """A line naming numeric packages whose versions differ between client and workers, or None."""
    versions = client.get_versions(packages=["numpy", "scipy", "solver_lib"])
    mine = versions["client"]["packages"]
    differ = set()
    for info in versions["workers"].values():
        for name in ("numpy", "scipy", "solver_lib"):
            if info["packages"].get(name) != mine.get(name):
                differ.add(name)
    if differ:
        return (f"warning: workers run other versions of {', '.join(sorted(differ))} than this client; "
                "their fields may differ in the last bits from serial runs")
    return None


def _error_text(exc, memory_limit):
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        limit = f" of {memory_limit}" if memory_limit else ""
        return (f"worker died while solving this mesh (restarted for exceeding its memory limit{limit}, "
                "or killed; see the worker log)")
    return f"{type(exc).__name__}: {exc}"


def _write_outputs(job, out_dir, result, settings, input_sha256):
    paths = job.outputs(out_dir)
    with atomic_open(paths["npz"], "wb") as fh:
        fh.write(result["npz"])
    if result["curves_obj"] is not None:
        with atomic_open(paths["curves"], "w", encoding="ascii") as fh:
            fh.write(result["curves_obj"])
    summary = {**result["summary"],
               "batch": {"input": str(job.path), "input_sha256": input_sha256, "settings": settings,
                         "peak_rss_mib": result["peak_rss_mib"], "worker": result["worker"]}}
    # the summary is written last: its presence marks the mesh's outputs complete
    _write_json(paths["summary"], summary)
    paths["failure"].unlink(missing_ok=True)
    return summary


def _write_failure(job, out_dir, row, settings, input_sha256, limits):
    """Record a failure, so that a rerun with the same input, settings and limits skips the mesh.

    Outputs of an earlier success (with other settings) are left in place.
    """
    _write_json(job.outputs(out_dir)["failure"], {
        "batch": {"input": str(job.path), "input_sha256": input_sha256, "settings": settings, "limits": limits,
                  "error": row["error"], "worker": row.get("worker")}})


def _write_json(path, data):
    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=2)
        fh.write("\n")


def run_batch(inputs, out_dir, settings, *, scheduler=None, n_workers=None, memory_limit=None,
              time_limit=None, force=False, stream=None):
    """Solve every mesh of ``inputs`` on Dask and write its outputs and the report into ``out_dir``.

    Parameters
    ----------
    inputs : list of str
        Mesh files, folders and glob patterns (see ``inputs.discover``).
    out_dir : str or Path
    settings : dict
        :func:`batch_settings` (solve options by name); stored in every summary, and a mesh
        whose stored settings and input hash match is skipped unless ``force``.
    scheduler : str, optional
        Address of a running scheduler; default a LocalCluster of ``n_workers`` single-threaded
        worker processes (default one per core) with ``memory_limit`` each.
    time_limit : float, optional
        Seconds per mesh.
    stream : text stream or None
        Where the progress bar goes (None: nowhere).

    Returns
    -------
    list of dict
        The report rows, in input order.
    """
    memory_bytes = _check_limits(n_workers, memory_limit, time_limit)
    args = solve_args(settings)
    jobs = discover(inputs)
    out_dir = Path(out_dir)
    _check_out_dir(out_dir)
    settings = json.loads(json.dumps(settings))  # the form it takes in a summary JSON
    limits = {"time_limit": time_limit, "memory_limit": memory_limit}
    rows = [None] * len(jobs)
    hashes = [job.sha256() for job in jobs]
    todo = []
    progress = ProgressBar(len(jobs), stream) if stream is not None else None
    for i, job in enumerate(jobs):
        earlier = None if force else earlier_outcome(job, out_dir, settings, hashes[i], limits)
        if earlier is None:
            todo.append(i)
            continue
        status, record = earlier
        if status == "ok":
            rows[i] = mesh_row(job, record, skipped=True)
        else:
            rows[i] = failed_row(job, record["batch"]["error"], skipped=True, worker=record["batch"].get("worker"))
        if progress:
            progress.advance(rows[i])
    try:
        if todo:
            _run_on_dask(jobs, hashes, todo, rows, out_dir, settings, limits, progress, args, scheduler=scheduler,
                         n_workers=n_workers, memory_limit=memory_limit, memory_bytes=memory_bytes,
                         time_limit=time_limit, stream=stream)
    finally:
        for i, job in enumerate(jobs):
            if rows[i] is None:
                rows[i] = failed_row(job, "interrupted before it finished", status="cancelled")
        write_report(rows, out_dir, settings)
        if progress:
            progress.close()
    return rows


def _run_on_dask(jobs, hashes, todo, rows, out_dir, settings, limits, progress, args, *, scheduler, n_workers,
                 memory_limit, memory_bytes, time_limit, stream):
    from distributed import wait

    with _dask_client(scheduler, n_workers, memory_limit) as client:
        if scheduler and stream is not None:
            warning = _version_warning(client)
            if warning:
                print(warning, file=stream)
        queue = list(reversed(todo))
        in_flight = {}  # future -> job index

        def submit_more():
            # a few tasks per worker thread in flight: the scheduler never holds every mesh's bytes
            window = 2 * max(1, sum(client.nthreads().values()))
            while queue and len(in_flight) < window:
                i = queue.pop()
                job = jobs[i]
                fut = client.submit(solve_mesh, job.read_files(), job.path.name, args, time_limit=time_limit,
                                    memory_limit=memory_bytes, source=str(job.path.parent),
                                    key=f"framefield-{job.name}-{os.urandom(4).hex()}", pure=False)
                in_flight[fut] = i

        def finish(i, row):
            if row["status"] == "failed":
                _write_failure(jobs[i], out_dir, row, settings, hashes[i], limits)
            rows[i] = row
            if progress:
                progress.advance(row)

        try:
            submit_more()
            while in_flight:
                try:
                    done, _ = wait(list(in_flight), timeout=0.5, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = ()
                for fut in done:
                    i = in_flight.pop(fut)
                    result = fut.result() if fut.status == "finished" else None
                    if result is None:
                        finish(i, failed_row(jobs[i], _error_text(fut.exception(), memory_limit)))
                    elif "error" in result:
                        finish(i, failed_row(jobs[i], result["error"], worker=result["worker"]))
                    else:
                        summary = _write_outputs(jobs[i], out_dir, result, settings, hashes[i])
                        finish(i, mesh_row(jobs[i], summary))
                    fut.release()
                submit_more()
                if progress:
                    progress.draw(tick=True)
        finally:
            if in_flight:  # interrupted: leave nothing running on the cluster
                client.cancel(list(in_flight))
