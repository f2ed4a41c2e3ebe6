"""FrameField worker: runs a solver job in a process separate from Blender. Never imports bpy.

Invoked by the add-on (``job.py``) as ``python worker.py REQUEST.json``: the request
(:mod:`protocol`: a :class:`~protocol.SolveRequest` or a :class:`~protocol.HexRequest`) names the
input and output files, the options (``SolveOptions`` / ``HexOptions`` of ``solver_lib.options``,
validated here again) and the folder of the ``solver_lib`` copy to load.

* ``solve``: ``pipeline.solve_surface`` on the request's surface (or ``pipeline.solve`` on its
  ``tet_mesh``: fTetWild is not deterministic, so a rerun on the same surface would otherwise get
  different tets); the field is written by ``fieldio.save_npz``.
* ``hexmesh``: ``hexmesh.mesher.hex_mesh`` on a field npz; writes ``vertices``, ``hexes`` (VTK
  order), ``scaled_jacobian`` and ``report_json``.

stdout carries only protocol messages (one JSON line each): Progress (first ``start``), Warning
(a ``MeshWarning``), then Done, or Error with exit status 1 (130 when interrupted). Anything else
written to stdout (a library's print, C code) is sent to stderr, which also gets the traceback of
an error.

The solver is loaded from the request's folder under its own name ``solver_lib`` (it uses only
relative imports, and importing it through the add-on package would import bpy); the add-on folder
itself is not put on ``sys.path``, so its other modules cannot shadow top-level ones.
"""

import importlib.util
import os
import sys
import time
import traceback
import warnings

import protocol  # beside this script, which Python puts first on sys.path


def message_channel():
    """A writer of protocol messages on the real stdout; file descriptor 1 and ``sys.stdout`` go
    to stderr from now on, so nothing else can land among the messages."""
    stream = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    sys.stdout.flush()
    os.dup2(2, 1)
    sys.stdout = sys.stderr

    def send(message):
        stream.write(protocol.encode(message) + "\n")
        stream.flush()

    return send


def import_solver(folder):
    """Import the ``solver_lib`` package inside ``folder`` as the top-level ``solver_lib``."""
    init = os.path.join(os.path.abspath(folder), "solver_lib", "__init__.py")
    if not os.path.isfile(init):
        raise ImportError(f"no solver_lib package in {folder}")
    spec = importlib.util.spec_from_file_location("solver_lib", init,
                                                  submodule_search_locations=[os.path.dirname(init)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["solver_lib"] = module
    spec.loader.exec_module(module)
    return module


def _forward_mesh_warnings(send, mesh_warning):
    """Send MeshWarnings to the parent as messages; other warnings go to stderr as usual."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, mesh_warning):
            send(protocol.Warning(str(message)))
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    warnings.simplefilter("always", mesh_warning)


def solve(request, send):
    """Run a :class:`protocol.SolveRequest`; returns the Done message."""
    from solver_lib.options import SolveOptions

    options = SolveOptions.from_dict(request.options)
    if not request.tet_mesh:
        from solver_lib.mesh import tetwild_process

        # fTetWild's child process loads while this one imports the solver and reads the surface;
        # its scratch goes into the job's folder, which the add-on removes even if it kills us
        tetwild_process.prestart(directory=os.path.dirname(os.path.abspath(request.input)))
    import numpy as np
    from solver_lib import fieldio, pipeline
    from solver_lib.core.validation import MeshWarning

    _forward_mesh_warnings(send, MeshWarning)

    def progress(stage, iteration, energy, tau):
        send(protocol.Progress(str(stage), int(iteration), None if energy is None else float(energy),
                               None if tau is None else float(tau)))

    started = time.perf_counter()
    if request.tet_mesh:
        from solver_lib.mesh.tetmesh import TetMesh

        earlier = fieldio.load_npz(request.tet_mesh)
        mesh = TetMesh.from_arrays(earlier["vertices"], earlier["tets"])
        result = pipeline.solve(mesh, progress=progress, **options.solve_kwargs())
    else:
        surface = fieldio.load_npz(request.input)
        result = pipeline.solve_surface(np.asarray(surface["vertices"], dtype=np.float64),
                                        np.asarray(surface["triangles"], dtype=np.int32), progress=progress,
                                        **options.surface_kwargs(), **options.solve_kwargs())
    fieldio.save_npz(result, request.output)
    return protocol.Done(time.perf_counter() - started,
                         {str(k): float(v) for k, v in (result.stage_seconds or {}).items()})


def hex_mesh(request, send):
    """Run a :class:`protocol.HexRequest`; returns the Done message."""
    import json

    import numpy as np
    from solver_lib import fieldio
    from solver_lib.hexmesh.mesher import hex_mesh as mesher
    from solver_lib.options import HexOptions

    options = HexOptions.from_dict(request.options)
    started = time.perf_counter()
    mesh, rotations = fieldio.load_field(request.field)
    result = mesher(mesh, rotations, progress=lambda stage: send(protocol.Progress(str(stage))),
                    **options.kwargs("hex"))
    fieldio.save_arrays(request.output, {"vertices": result.vertices, "hexes": result.hexes,
                                         "scaled_jacobian": result.scaled_jacobian,
                                         "report_json": np.array(json.dumps(result.report.as_dict()))})
    seconds = {str(k): float(v) for k, v in result.stage_seconds.items()}
    return protocol.Done(time.perf_counter() - started, seconds)


#: request kind -> its runner
RUNNERS = {protocol.SolveRequest.kind: solve, protocol.HexRequest.kind: hex_mesh}


def run_job(request, send):
    """Load the request's solver and run the request (tests replace this to fail or hang)."""
    import_solver(request.solver)
    send(RUNNERS[request.kind](request, send))


def main(argv=None):
    """Run the request named by the only argument; returns the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    send = message_channel()
    try:
        send(protocol.Progress("start"))
        if len(argv) != 1:
            raise ValueError(f"usage: worker.py REQUEST.json (got {len(argv)} arguments)")
        run_job(protocol.read_request(argv[0]), send)
        return 0
    except KeyboardInterrupt:
        send(protocol.Error("KeyboardInterrupt", "interrupted"))
        return 130
    except Exception as exc:  # noqa: BLE001 - the parent gets the reason, stderr the traceback
        traceback.print_exc()
        send(protocol.Error(type(exc).__name__, str(exc)))
        return 1


if __name__ == "__main__":
    sys.exit(main())
