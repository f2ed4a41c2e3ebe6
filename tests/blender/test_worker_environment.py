"""The add-on's worker runs on one BLAS thread, as the CLI does (``solver_lib.core.threads``)."""

import subprocess
import sys

from framefield_addon.solver_lib.core.threads import ONE_BLAS_THREAD
from framefield_addon.worker.job import child_environment


def test_worker_runs_on_one_blas_thread_whatever_blender_has(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    names = sorted(ONE_BLAS_THREAD)
    code = f"import os; print(' '.join(os.environ[k] for k in {names!r}))"
    out = subprocess.run([sys.executable, "-c", code], env=child_environment(), capture_output=True, text=True,
                         check=True)
    assert out.stdout.split() == ["1"] * len(names)
