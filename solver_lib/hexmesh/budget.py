"""The hex stage's budget, before any work: estimated hex count and peak memory from the tet mesh
and the hex size, and the refusal of a run that would not fit.

The hex count is the domain's volume over the hex volume ``h^3`` (the map's integer grid has unit
cells of edge h). The memory follows the tets (the map's sparse systems, the per-tet frames and
the extraction's per-tet cell search) plus the hexes; the coefficients are a fit to the peak
resident memory of :func:`mesher.hex_mesh` with the iterative solver on compact balls, at the
default hex size and at small ones (``scripts/bench_scaling.py``, ``scripts/bench_hex_budget.py``,
docs/benchmarks/hex_scaling.md), with a margin. The direct
reference solver (``solver="direct"``) needs far more (sparse LU fill) and is not budgeted.

:func:`check_request` is every check a hex request passes before any work (the hex size against
the domain, then the budget), so a command can make them before it solves the field.
"""

from dataclasses import dataclass

import numpy as np

from ..options import HexOptions

__all__ = ["HexBudget", "estimate", "check_budget", "check_request", "default_hex_size", "available_memory_bytes",
           "MEMORY_BASE_BYTES", "MEMORY_BYTES_PER_TET", "MEMORY_BYTES_PER_HEX"]

#: peak memory model of the hex stage with the iterative solver: the process's peak resident memory
#: was 160, 212, 402 and 703 MB on balls of 10k, 35k, 83k and 162k tets at the default hex size
#: (3.9 kB per tet beyond ~100 MB, docs/benchmarks/hex_scaling.md). At small hex sizes the hexes
#: decide: 7.1 kB per hex on balls of 10k and 48k tets with 40k-600k hexes (the extraction, the
#: boundary fit and the untangling; scripts/bench_hex_budget.py), given a margin here
MEMORY_BASE_BYTES = 120 * 2 ** 20
MEMORY_BYTES_PER_TET = 4000
MEMORY_BYTES_PER_HEX = 9000


@dataclass(frozen=True)
class HexBudget:
    """hexes: estimated hex count; memory_bytes: estimated peak resident memory of the stage;
    tets, hex_size: what the estimate was made from."""

    hexes: int
    memory_bytes: int
    tets: int
    hex_size: float

    def describe(self):
        return (f"about {self.hexes:,} hexes at hex size {self.hex_size:.4g} from {self.tets:,} tets, "
                f"about {self.memory_bytes / 2 ** 30:.2f} GiB")


def default_hex_size(mesh):
    """Mean edge length of the tet mesh."""
    return mesh.mean_edge_length


def estimate(mesh, hex_size):
    """:class:`HexBudget` of hex meshing the TetMesh ``mesh`` at hex edge length ``hex_size``."""
    hex_size = float(hex_size)
    if not (np.isfinite(hex_size) and hex_size > 0):
        raise ValueError(f"hex_size must be a positive number, got {hex_size}")
    volume = float(np.sum(mesh.volumes))
    hexes = int(np.rint(volume / hex_size ** 3))
    memory = MEMORY_BASE_BYTES + MEMORY_BYTES_PER_TET * int(mesh.n_tets) + MEMORY_BYTES_PER_HEX * hexes
    return HexBudget(hexes=hexes, memory_bytes=int(memory), tets=int(mesh.n_tets), hex_size=hex_size)


def available_memory_bytes():
    """Memory the system can give now without swapping (``MemAvailable`` on Linux, psutil
    elsewhere), or None when unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 - psutil missing: no memory limit
        return None


def check_budget(mesh, hex_size, *, max_hexes=None, max_memory_bytes=None):
    """The :class:`HexBudget` of the run; ValueError, with the estimate, when it exceeds
    ``max_hexes`` (None: no limit) or ``max_memory_bytes`` (None: :func:`available_memory_bytes`;
    0 or a negative number: no limit)."""
    budget = estimate(mesh, hex_size)
    if max_hexes is not None and budget.hexes > int(max_hexes):
        raise ValueError(f"the hex mesh would be too large: {budget.describe()}, above the limit of "
                         f"{int(max_hexes):,} hexes: choose a larger hex size")
    limit = available_memory_bytes() if max_memory_bytes is None else int(max_memory_bytes)
    if limit is not None and limit > 0 and budget.memory_bytes > limit:
        raise ValueError(f"the hex mesh would not fit in memory: {budget.describe()}, above the "
                         f"{limit / 2 ** 30:.2f} GiB available: choose a larger hex size or a coarser tet mesh")
    return budget


def check_request(mesh, hex_size=None, *, max_hexes=None, max_memory_bytes=None):
    """The :class:`HexBudget` of hex meshing the TetMesh ``mesh`` at ``hex_size`` (None: the
    :func:`default_hex_size`), after the checks :func:`mesher.hex_mesh` makes before any work:
    ValueError when the size is bad for the domain (``HexOptions.validate``) or the run does not
    fit (:func:`check_budget`). The budget's ``hex_size`` is the size the mesher will use."""
    if hex_size is None:
        hex_size = default_hex_size(mesh)
    hex_size = float(HexOptions(hex_size=hex_size).validate(diagonal=mesh.bbox_diagonal).hex_size)
    return check_budget(mesh, hex_size, max_hexes=max_hexes, max_memory_bytes=max_memory_bytes)
