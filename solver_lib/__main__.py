import os
import sys

from .core.threads import ONE_BLAS_THREAD

# before numpy loads (core.threads says why)
os.environ.update(ONE_BLAS_THREAD)

from .commands.cli import main

sys.exit(main())
