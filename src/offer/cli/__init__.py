"""The ``offer`` command line: one module per command; each parses, calls, prints and exits."""

from offer.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
