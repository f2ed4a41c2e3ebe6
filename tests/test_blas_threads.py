"""The solver's processes run on one BLAS thread (``solver_lib.core.threads`` says why)."""

import subprocess
import sys
from pathlib import Path

from solver_lib.core.threads import ONE_BLAS_THREAD

ROOT = Path(__file__).resolve().parents[1]
#: prints the pin's variables as the process sees them, and whether numpy was loaded already
REPORT = ("import os, sys; print(' '.join(os.environ.get(k, '-') for k in {names!r}), 'numpy' in sys.modules)"
          .format(names=sorted(ONE_BLAS_THREAD)))


def _python(code, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), **env}).stdout.split()


def test_the_pin_is_importable_before_numpy():
    # the variables act only if set before numpy loads, so the module that holds them must not load it
    assert _python("import solver_lib.core.threads; " + REPORT) == ["-", "-", "-", "False"]


def test_the_cli_pins_before_numpy_loads():
    code = ("import runpy, sys; sys.argv = ['solver_lib', '--help']\n"
            "try:\n    runpy.run_module('solver_lib', run_name='__main__', alter_sys=True)\n"
            "except SystemExit:\n    pass\n" + REPORT)
    words = _python(code, OPENBLAS_NUM_THREADS="2")
    assert words[-4:-1] == ["1", "1", "1"]  # after the help text


def test_benchmark_children_run_on_one_thread(monkeypatch):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import hexme_benchmark
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    code = "import os, sys; sys.stderr.write(os.environ['OPENBLAS_NUM_THREADS'] + os.environ['OMP_NUM_THREADS'])"
    exit_code, _, tail = hexme_benchmark._run_child([sys.executable, "-c", code], timeout=60)
    assert (exit_code, tail) == (0, "11")
