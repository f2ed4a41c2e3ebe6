"""The add-on's real worker with its job replaced, for tests: ``python worker_hooks.py MODE REQUEST``.

MODE ``crash`` fails after the worker's start message, ``hang`` waits after it (to be killed),
``old-protocol`` speaks protocol version 0 (and then hangs), ``chatty`` writes to stdout
and file descriptor 1 before failing. Tests inject it with
``WorkerJob.worker_command = (this file, MODE)``; production code has no test hooks.
"""

import os
import sys
import time

WORKER_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "framefield_addon", "worker")
sys.path.insert(0, WORKER_DIR)

import protocol  # noqa: E402
import worker  # noqa: E402


def crash(request, send):
    raise RuntimeError("the test hook fails this job: failing on purpose")


def hang(request, send):
    time.sleep(600)


def chatty(request, send):
    print("a library prints to stdout")
    sys.stdout.flush()
    os.write(1, b"C code writes to file descriptor 1\n")
    crash(request, send)


HOOKS = {"crash": crash, "hang": hang, "old-protocol": hang, "chatty": chatty}

if __name__ == "__main__":
    mode = sys.argv.pop(1)
    if mode == "old-protocol":
        protocol.PROTOCOL_VERSION = 0  # every message, from the start message on, is of version 0
    worker.run_job = HOOKS[mode]
    sys.exit(worker.main())
