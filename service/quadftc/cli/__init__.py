"""The `quadftc` command line: one module per subcommand, each with `main(args)`."""

from quadftc.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
