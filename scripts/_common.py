"""What the scripts share: the data folder, the output folder and the command-line flags.

Every script under ``scripts/`` builds its parser with :func:`parser`, adds the flags it takes
with the ``add_*`` functions (same names and meanings in every script) and reads them with
:func:`parse_args`:

``--data DIR``
    the shared data folder; default ``$FRAMEFIELD_DATA`` or ``../shared/data/arff`` beside the
    project root.
``--mesh PATH [PATH ...]``
    tet mesh(es): a path, or a name of :data:`SHARED_MESHES` (``prism``, ``gear``,
    ``sphere_r0.12``, ...). Names and relative paths that do not exist from the working
    directory are looked up under ``--data``; a folder stands for the ``*.mesh`` files in it,
    smallest first.
``--out DIR``
    where the script writes its files; default ``out/<script name>/`` under the project root.
``--seed``, ``--variety``, ``--method``
    as in ``python -m solver_lib solve``, with the same choices and defaults.

The module is found because Python puts a script's own folder first on ``sys.path``; the solver
comes from the editable install of ``scripts/setup_env.sh``.
"""

import argparse
import functools
import os
from pathlib import Path

from solver_lib import options

PROJECT_ROOT = Path(__file__).resolve().parents[1]
#: environment variable that overrides the default data folder
DATA_ENV = "FRAMEFIELD_DATA"
#: short names of the shared meshes, as paths under the data folder
SHARED_MESHES = {
    **{f"sphere_r{r / 100:.2f}": f"spheres/sphere_r{r / 100:.2f}.mesh" for r in range(17, 5, -1)},
    "prism": "prism/prism.node", "gear": "78322_gear.2.mesh", "genus3": "genus3.mesh",
    "hilbert": "53754_hilbert.mesh",
}


def default_data_dir():
    """``$FRAMEFIELD_DATA`` if set, else ``<project root>/../shared/data/arff``."""
    return Path(os.environ.get(DATA_ENV) or PROJECT_ROOT.parent / "shared" / "data" / "arff")


def default_out_dir(script):
    """``<project root>/out/<script name>``, for the script file ``script`` (pass ``__file__``)."""
    return PROJECT_ROOT / "out" / Path(script).stem


def cache_dir(name):
    """``<project root>/out/cache/<name>``: results that several scripts reuse (not created)."""
    return PROJECT_ROOT / "out" / "cache" / name


def parser(script, doc):
    """An ArgumentParser for the script file ``script`` whose help is the module docstring ``doc``."""
    return argparse.ArgumentParser(prog=Path(script).name, description=doc,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def add_data(parser):
    parser.add_argument("--data", type=Path, default=default_data_dir(), metavar="DIR",
                        help=f"shared data folder (default: ${DATA_ENV}, else ../shared/data/arff: %(default)s)")


def add_mesh(parser, *, default=None, many=False, required=False):
    """``--mesh``: one tet mesh (with ``many``, one or more); also adds ``--data``.

    :func:`parse_args` resolves the values to a Path (with ``many``, a list of Paths)."""
    add_data(parser)
    parser.add_argument("--mesh", nargs="+" if many else None, default=default, required=required,
                        metavar="PATH", help=f"tet mesh{'es' if many else ''}: a path or a shared mesh's name "
                                             "(sphere_r0.17 ... sphere_r0.06, prism, gear, genus3, hilbert), "
                                             "relative ones looked up under --data too; a folder means its .mesh "
                                             "files (default: %(default)s)")
    parser.set_defaults(_mesh_many=many)


def add_out(parser, script):
    """``--out DIR``, default ``out/<script name>/`` under the project root (created by parse_args)."""
    parser.add_argument("--out", type=Path, default=default_out_dir(script),
                        help="folder for the files this script writes (default: %(default)s)")


def add_seed(parser):
    parser.add_argument("--seed", type=int, default=options.DEFAULT_SEED, help="random seed (default: %(default)s)")


def add_variety(parser, *, both=False):
    """``--variety``; with ``both``, the extra choice ``both`` (the default) means every variety."""
    choices = options.VARIETIES + (("both",) if both else ())
    parser.add_argument("--variety", choices=choices, default="both" if both else options.DEFAULT_VARIETY)


def add_method(parser):
    parser.add_argument("--method", choices=options.FIELD_METHODS, default=options.DEFAULT_METHOD)


def mesh_name(path):
    """The shared name of the mesh file ``path`` (see :data:`SHARED_MESHES`), else its stem."""
    path = Path(path)
    for name, relative in SHARED_MESHES.items():
        if path.parts[-len(Path(relative).parts):] == Path(relative).parts:
            return name
    return path.stem


def resolve_mesh(value, data):
    """Paths of the ``--mesh`` value ``value`` (a list: a folder gives several), as documented above;
    ValueError if there is none."""
    if value in SHARED_MESHES:
        path = data / SHARED_MESHES[value]
    else:
        path = Path(value)
        if not path.exists() and not path.is_absolute():
            path = data / value
    if path.is_dir():
        found = sorted(path.glob("*.mesh"), key=lambda p: p.stat().st_size)
        if not found:
            raise ValueError(f"no .mesh files in {path}")
        return found
    if not path.exists():
        raise ValueError(f"{value!r} not found (looked in the working directory and {data})")
    return [path]


def parse_args(parser, argv=None):
    """Parse, then resolve ``--mesh`` to Paths (a list with ``many``) and create ``--out``."""
    args = parser.parse_args(argv)
    many = vars(args).pop("_mesh_many", None)
    if many is not None and args.mesh is not None:
        values = [args.mesh] if isinstance(args.mesh, (str, Path)) else args.mesh
        try:
            paths = [p for value in values for p in resolve_mesh(str(value), args.data)]
        except ValueError as exc:
            parser.error(f"argument --mesh: {exc}")
        if many:
            args.mesh = paths
        elif len(paths) != 1:
            parser.error(f"argument --mesh: {args.mesh!r} names {len(paths)} meshes; this script takes one")
        else:
            args.mesh = paths[0]
    if getattr(args, "out", None) is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    return args


def machine_yardstick(*, divisions=30, steps=40, repeats=5):
    """Milliseconds of one fixed step of the diffusion CG's kind of work, on this thread: the
    product of ``ball_mesh(divisions)``'s M + L with (n, 9) coefficients, one inner product and
    one scaling (a normalized power iteration), the median over ``repeats`` runs of ``steps``.

    On a shared virtual machine the same code runs up to 2x slower or faster from hour to hour at
    the same load average; this figure moves with it, so runs of different hours can be compared.
    """
    import time

    import numpy as np

    K = _yardstick_matrix(divisions)
    x = np.random.default_rng(0).standard_normal((K.shape[0], 9))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            y = K @ x
            x = y * (1.0 / np.sqrt(np.einsum("ij,ij->", x, y)))
        times.append((time.perf_counter() - start) / steps)
    return 1e3 * float(np.median(times))


@functools.lru_cache(maxsize=None)
def _yardstick_matrix(divisions):
    """M + L of ``ball_mesh(divisions)`` (built once per process: the yardstick runs before and
    after a benchmark)."""
    from solver_lib.mesh.fem import mass_matrix, stiffness_matrix
    from solver_lib.mesh.generation import ball_mesh

    mesh = ball_mesh(divisions)
    return (mass_matrix(mesh) + stiffness_matrix(mesh)).tocsr()
