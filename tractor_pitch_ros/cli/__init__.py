"""
``tractor-pitch``: the suite's command line, one module per subcommand.

Each subcommand module exposes ``register(subparsers)`` (adds its parser and sets
``handler``). Only the module of the subcommand on the command line is imported (the others
appear in ``--help`` with their one-line help from :data:`SUBCOMMANDS`), so ``line`` does not
pay for the estimator, the simulator or rosbags. Errors the user can cause
(:class:`TractorPitchError`, bad arguments) print one line and exit with status 2; no
traceback reaches the user.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Sequence

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - before numpy's first import
from tractor_pitch_ros.console import EXIT_USAGE, ArgumentParser, UsageError
from tractor_pitch_ros.core.errors import TractorPitchError

SUBCOMMANDS = {
    'line': '100 %% anti-dive/anti-lift line and pitch at one operating point',
    'simulate': 'simulate a manoeuvre: rosbag2 bag of the sensors plus truth.csv',
    'analyze': 'run the estimator over a rosbag2 bag: CSV, events table (and PNG, bag) of '
               'the estimates',
    'design': 'the front suspension pole that minimises the weighted pitch of a duty '
              'cycle',
    'batch': 'analyze many recordings on Dask: events.parquet, failures.csv, summary.md',
    'closed-loop': 'simulator, estimator and controller over loopback DDS: passive against '
                   'active suspension',
}
"""Modules of this package that provide a subcommand each, and their one-line help."""


def _chosen(argv: Sequence[str]) -> str | None:
    """Return the subcommand named in ``argv`` (its first argument that is not an option)."""
    return next((arg for arg in argv if not arg.startswith('-')), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """
    Build the top-level parser; the subcommand in ``argv`` gets its full parser.

    Without ``argv`` every subcommand is registered in full (documentation, tests).
    """
    parser = ArgumentParser(prog='tractor-pitch', description=(
        'Anti-dive line and pitch of farm tractors with a suspended front axle '
        '(Gobbi, Mastinu, Previati, J. Terramechanics 56, 2014).'))
    subparsers = parser.add_subparsers(dest='command', required=True, parser_class=ArgumentParser)
    chosen = None if argv is None else _chosen(argv)
    for name, help_text in SUBCOMMANDS.items():
        if argv is not None and name != chosen:
            subparsers.add_parser(name, help=help_text)
            continue
        module_name = f'{__name__}.{name.replace("-", "_")}'
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name != module_name:
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tractor-pitch`` console script."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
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
    except BrokenPipeError:  # stdout closed early (``| head``): no traceback, no more output
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print(f'tractor-pitch {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
