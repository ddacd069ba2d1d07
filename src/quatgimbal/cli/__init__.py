"""The command line: the only layer that parses arguments or prints (see :mod:`.app`)."""

from .app import build_parser, main

__all__ = ["build_parser", "main"]
