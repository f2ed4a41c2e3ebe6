import os
import sys

# One BLAS thread, set before numpy loads: threaded BLAS reductions change the last bits of a
# field, and the same options must give the same field serially and in batch workers.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

from .commands.cli import main

sys.exit(main())
