"""
What the console scripts share (``tractor-pitch``, ``bag_replay``): one usage error, one exit.

A bad argument is one line on stderr, ``PROG: error: MESSAGE (see --help)``, and exit status
:data:`EXIT_USAGE`; so is every error a user can cause (:class:`TractorPitchError`).
"""

from __future__ import annotations

import argparse
from typing import NoReturn

from tractor_pitch_ros.core.errors import ParameterError

EXIT_USAGE = 2
"""Exit status of every user error (bad arguments, bad input, bad configuration)."""


class UsageError(ParameterError):
    """A command-line argument is wrong; ``prog`` is the (sub)command that refused it."""

    def __init__(self, message: str, prog: str) -> None:
        super().__init__(message)
        self.prog = prog


class ArgumentParser(argparse.ArgumentParser):
    """Argument parser whose errors raise :class:`UsageError` (one line, no usage dump)."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's contract
        raise UsageError(f'{message} (see --help)', self.prog)
