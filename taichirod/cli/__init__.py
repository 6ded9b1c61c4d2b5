"""Command line: `taichirod run|check|plot|render|sweep|modes ...` (also `python -m taichirod`).

Exit codes: 0 success, 2 user error (bad scene, bad arguments, an output
folder that would be overwritten: one line on stderr, no traceback), 3 the
run blew up (the last good frame and a checkpoint of its state are kept),
130/143 interrupted by SIGINT/SIGTERM (a checkpoint was written; continue
with `taichirod run --resume OUT`).

One module per command (`run`, `check`, `plot`, `render`, `sweep`, `modes`), each with its `cmd_*(args)
-> int` and `register(subparsers)`; `args` holds the argument types and helpers they share. This
module builds the parser and maps exceptions to one-line messages and exit codes.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import BlowUpError, SceneError, UserError
from ..messages import one_line
from ..runner import RunInterrupted
from ..version import __version__
from . import check, modes, plot, render, run, sweep

# the commands, in the order `taichirod --help` lists them; each module's `register(subparsers)`
# adds its subcommand with `func(args) -> int`. The last three only read an output folder (plot,
# render) or drive runs (sweep, which imports Dask only when it runs).
COMMANDS = (run, check, plot, render, sweep, modes)
EXTRA_COMMANDS = ("cli.plot", "cli.render", "cli.sweep", "cli.modes")   # beyond run and check (docs/gen_reference.py)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (a `UserError`, exit code 2) instead of
    usage + message; `--help` still prints the full help."""

    def error(self, message):
        raise UserError(f"{message} (see `{self.prog} --help`)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="taichirod", description="Dynamics of twisted elastic rods (Klapper 1996).",
                epilog="exit codes: 0 success, 2 user error (bad scene or arguments), 3 the run blew up, "
                       "130/143 interrupted by SIGINT/SIGTERM (a checkpoint was written)")
    p.add_argument("--version", action="version", version=f"taichirod {__version__}",
                   help="print the package version and exit")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return p


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except SystemExit as exc:             # --help / --version
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except SceneError as exc:
        for err in exc.errors:            # every problem of the scene, one line each
            print(f"taichirod: scene error: {one_line(err)}", file=sys.stderr)
        return exc.exit_code
    except UserError as exc:
        print(f"taichirod: error: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except BlowUpError as exc:
        print(f"taichirod: blow-up: {one_line(exc)}", file=sys.stderr)
        return BlowUpError.exit_code
    except RunInterrupted as exc:
        print(f"taichirod: interrupted: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("taichirod: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:                # disk full, permissions: not a bug, no traceback
        print(f"taichirod: error: {one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
