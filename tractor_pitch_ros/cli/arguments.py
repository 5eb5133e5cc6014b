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
