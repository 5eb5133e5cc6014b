"""
``tractor-pitch``: the suite's command line, one module per subcommand.

Each subcommand module exposes ``register(subparsers)`` (adds its parser and sets
``handler``). Errors the user can cause (:class:`TractorPitchError`, bad arguments) print
one line and exit with status 2; no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - before numpy's first import
from tractor_pitch_ros.console import EXIT_USAGE, ArgumentParser, UsageError
from tractor_pitch_ros.core.errors import TractorPitchError

SUBCOMMANDS = ('line', 'simulate', 'analyze', 'design', 'closed_loop')
"""Modules of this package that provide a subcommand each."""


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand registered."""
    parser = ArgumentParser(prog='tractor-pitch', description=(
        'Anti-dive line and pitch of farm tractors with a suspended front axle '
        '(Gobbi, Mastinu, Previati, J. Terramechanics 56, 2014).'))
    subparsers = parser.add_subparsers(dest='command', required=True, parser_class=ArgumentParser)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f'{__name__}.{name}')
        except ModuleNotFoundError as err:
            if err.name != f'{__name__}.{name}':
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tractor-pitch`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as err:
        print(f'{err.prog}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.handler(args) or 0)
    except TractorPitchError as err:
        print(f'tractor-pitch {args.command}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f'tractor-pitch {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
