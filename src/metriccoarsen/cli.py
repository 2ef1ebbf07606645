"""Command line: ``metriccoarsen info|coarsen|metric|demo|compare|solve-bench``.

The parser shell and the dispatch: each sub-command's arguments and behaviour
live in its module of :mod:`metriccoarsen.commands`.

This is the only module that turns exceptions into exit codes: 0 success,
2 bad input or usage (one ``metriccoarsen: error:`` line on stderr, no
traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from importlib import import_module

PROG = "metriccoarsen"


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise UsageError(message)


def _command_modules() -> dict:
    """Sub-command name -> its module of :mod:`metriccoarsen.commands`, in ``--help`` order."""
    from .commands import MODULES

    mods = (import_module(f".commands.{m}", __package__) for m in MODULES)
    return {mod.NAME: mod for mod in mods}


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog=PROG, description="Metric-based coarsening of 2D/3D hybrid meshes.")
    ap.add_argument("--version", action="version", version=f"{PROG} " + _version())
    sub = ap.add_subparsers(dest="command", parser_class=_Parser)
    for name, mod in _command_modules().items():
        mod.add_arguments(sub.add_parser(name, help=mod.HELP))
    return ap


def _version() -> str:
    from . import __version__

    return __version__


def _die(msg: str, code: int = 2) -> int:
    msg = " ".join(str(msg).split())  # one line
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return code


def _dispatch(args) -> int:
    return _command_modules()[args.command].run(args)


def main(argv=None) -> int:
    from .model.errors import InputError, MetricCoarsenError

    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except UsageError as e:
        return _die(e)
    if not args.command:
        return _die(f"missing command ({', '.join(_command_modules())}); see --help")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            return _dispatch(args)
    except UsageError as e:
        return _die(e)
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        return _die(e)
    except ValueError as e:  # numpy parse errors and the like raised on bad input
        return _die(e)
    except MetricCoarsenError as e:
        return _die(f"internal: {e}", 1)
    except KeyboardInterrupt:
        return _die("interrupted", 130)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"{PROG}: warning: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
