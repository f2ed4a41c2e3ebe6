"""Command-line flags generated from the option schema (:mod:`options`): the ``solve`` flags
shared by ``solve`` and ``batch``, ``--hex-size``, and the add-on's headless driver's flags.
Also the exit statuses of every command."""

import argparse
import sys

from ..options import CLI, HexOptions, SolveOptions

#: exit statuses of every command: bad input or an I/O error, out of memory, interrupted (Ctrl-C)
EXIT_BAD_INPUT, EXIT_OUT_OF_MEMORY, EXIT_INTERRUPTED = 2, 3, 130


def flag_of(option):
    """How the commands spell an option in messages: its flag (``--seed``)."""
    return option.flag


def _help(option):
    if option.type is bool and option.default:
        return f"switch off (on by default): {option.help}"
    if option.optional:
        return option.help + (f" (default: {option.none_means})" if option.none_means else "")
    if option.type is int:
        return f"{option.help} (default {option.default:,})"
    return f"{option.help} (default {option.default:g})" if option.type is float else \
        f"{option.help} (default {option.default})"


def _checked_type(option, addon):
    """An argparse ``type`` that converts and checks against the option's (or the add-on's) limits."""
    def convert(text):
        try:
            value = option.type(text)
        except ValueError:
            raise argparse.ArgumentTypeError(option.requirement(text, addon=addon)) from None
        problem = option.requirement(value, addon=addon)
        if problem is not None:
            raise argparse.ArgumentTypeError(problem)
        return value
    convert.__name__ = option.type.__name__  # argparse names the type in its "invalid" message
    return convert


def add_option_flags(parser, schema, frontend=CLI, *, check=False):
    """Add a flag per option of ``schema`` (an options class) that ``frontend`` offers.

    A str option with choices takes one of them, a bool that is on by default is a ``--no-NAME``
    switch, and the rest take a value of the option's type; every flag stores into the option's
    name. ``check``: convert through :meth:`options.Option.requirement` so argparse refuses a bad
    value itself (with the add-on's limits for ``frontend`` ``HEADLESS``); otherwise values are
    checked afterwards by :func:`options_from_args` (a one-line error and exit status 2).
    """
    addon = frontend != CLI
    for option in schema.offered(frontend):
        kwargs = {"dest": option.name, "help": _help(option)}
        if option.type is bool:
            parser.add_argument(option.flag, action="store_false" if option.default else "store_true", **kwargs)
            continue
        if option.choices is not None:
            kwargs["choices"] = option.choices
        else:
            kwargs["type"] = _checked_type(option, addon) if check else option.type
        parser.add_argument(option.flag, default=option.default, **kwargs)


def options_from_args(args, schema, frontend=CLI):
    """Validated ``schema`` options from parsed :func:`add_option_flags` flags (ValueError names
    the flag)."""
    return schema.from_attributes(args, flag_of, frontend)


def option_flags(values, frontend=CLI):
    """The command-line flags that give options ``values`` (an options instance) to a command
    whose flags :func:`add_option_flags` made; None values and defaulted switches are left out."""
    argv = []
    for option in type(values).offered(frontend):
        value = getattr(values, option.name)
        if value is None:
            continue
        if option.type is bool:
            if value != option.default:
                argv.append(option.flag)
            continue
        argv += [option.flag, repr(float(value)) if option.type is float else str(value)]
    return argv


def add_solve_options(parser):
    """The flags shared by every command that computes a field (``solve``, ``batch``)."""
    add_option_flags(parser, SolveOptions)


def solve_options(args):
    """Validated :class:`options.SolveOptions` of parsed :func:`add_solve_options` flags."""
    return options_from_args(args, SolveOptions)


def add_hex_options(parser):
    """The hex mesher's flags (``--hex-size``)."""
    add_option_flags(parser, HexOptions)


def hex_options(args):
    """Validated :class:`options.HexOptions` of parsed :func:`add_hex_options` flags."""
    return options_from_args(args, HexOptions)


def exit_status(exc, *, interrupted="error: interrupted (no output written)"):
    """Print the one-line message a command ends with for ``exc`` and return its exit status.

    ValueError / OSError (bad input, unwritable output) -> 2, MemoryError -> 3,
    KeyboardInterrupt -> 130 with the message ``interrupted``; anything else is re-raised.
    """
    if isinstance(exc, KeyboardInterrupt):
        print(interrupted, file=sys.stderr)
        return EXIT_INTERRUPTED
    if isinstance(exc, MemoryError):
        print(f"error: out of memory: {exc}", file=sys.stderr)
        return EXIT_OUT_OF_MEMORY
    if isinstance(exc, (ValueError, OSError)):
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    raise exc


__all__ = ["EXIT_BAD_INPUT", "EXIT_OUT_OF_MEMORY", "EXIT_INTERRUPTED", "add_option_flags", "options_from_args",
           "option_flags", "add_solve_options", "solve_options", "add_hex_options", "hex_options", "exit_status",
           "flag_of"]
