"""The ``quatgimbal`` command line.

Every command has ``--help``. Bad input prints one line (``quatgimbal: error: ...``) and
exits with status 2; Ctrl-C exits with 130 after the gimbal is stopped and the record
closed. Degrees at the command line, radians inside.

Each command group is a module of this package with ``register(sub)``; ``COMMAND_MODULES``
lists them in the order ``--help`` shows them.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import QuatgimbalError

EXIT_ERROR = 2
EXIT_INTERRUPT = 130
#: the modules of this package that add commands, in --help order
COMMAND_MODULES = ("demo", "motion", "plot", "servos", "replay", "identify", "characterize")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quatgimbal", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"quatgimbal {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__package__}.{name}").register(sub)
    return parser


def _version() -> str:
    from .. import __version__

    return __version__


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (QuatgimbalError, ValueError) as exc:  # ValueError: the core's input validation
        print(f"quatgimbal: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("\nquatgimbal: interrupted; gimbal stopped, record closed", file=sys.stderr)
        return EXIT_INTERRUPT


if __name__ == "__main__":
    sys.exit(main())
