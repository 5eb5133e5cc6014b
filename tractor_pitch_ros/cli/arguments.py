"""Argument types shared by the subcommands: each refuses bad text with a one-line reason."""

from __future__ import annotations

import argparse
import math


def finite_or_inf(text: str) -> float:
    """Parse a number that may be ``inf``; NaN is refused."""
    try:
        value = float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from err
    if math.isnan(value):
        raise argparse.ArgumentTypeError('NaN is not an operating point')
    return value


def finite(text: str) -> float:
    """Parse a finite number."""
    value = finite_or_inf(text)
    if math.isinf(value):
        raise argparse.ArgumentTypeError(f'must be finite: {text!r}')
    return value


def non_negative_int(text: str) -> int:
    """Parse an integer >= 0 (a seed, a count)."""
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from err
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0: {text!r}')
    return value


DECEL_G_REPLACED = ("--decel-g was replaced by --accel-g with the paper's sign: braking is "
                    'negative')
"""What a user who passes the withdrawn ``--decel-g`` reads."""


class _Withdrawn(argparse.Action):
    """A withdrawn flag, hidden from ``--help``: using it is a one-line usage error."""

    def __init__(self, option_strings: list[str], dest: str, *, message: str) -> None:
        super().__init__(option_strings, dest, nargs='?', help=argparse.SUPPRESS)
        self.message = message

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        parser.error(self.message)


def add_accel_g(parser: argparse.ArgumentParser, default: float | None, text: str) -> None:
    """
    Add ``--accel-g A``, the longitudinal acceleration in g with the paper's sign.

    Negative is braking (the paper's tables: -0.3 g, -0.5 g), positive traction. The
    withdrawn ``--decel-g`` fails with :data:`DECEL_G_REPLACED`, whatever its value.
    """
    parser.add_argument('--accel-g', type=finite, default=default, metavar='A', help=text)
    parser.add_argument('--decel-g', action=_Withdrawn, message=DECEL_G_REPLACED)
