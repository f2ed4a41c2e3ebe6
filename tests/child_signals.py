"""Signals for the commands the tests start and then interrupt."""

import signal


def default_sigint():
    """``preexec_fn`` for the child: SIGINT back to its default. A shell's background job starts
    with SIGINT ignored and children inherit that, so a Ctrl-C test run from one would see the CLI
    ignore the signal; a terminal's Ctrl-C reaches the CLI with the default."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
