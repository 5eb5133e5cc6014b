"""
The suite's exceptions, one hierarchy for every layer.

Every error a user can cause derives from :class:`TractorPitchError` and from the builtin
that fits, so callers may catch either. Messages name the input and the problem.
"""


class TractorPitchError(Exception):
    """Base of every error this package raises on purpose."""


class ParameterError(TractorPitchError, ValueError):
    """A vehicle, filter or node parameter is missing, of the wrong type or out of range."""


class OperatingPointError(TractorPitchError, ValueError):
    """An operating point (forces, ratio, alpha) is inconsistent with the paper's model."""


class InputError(TractorPitchError, ValueError):
    """
    A measurement is malformed: NaN where a value is required, wrong names or lengths.

    ``reason`` is a short, stable key of the kind of problem (e.g. ``length_mismatch``), for
    counting rejections; the message says the details.
    """

    def __init__(self, message: str, *, reason: str = 'malformed') -> None:
        super().__init__(message)
        self.reason = reason


class ManoeuvreError(TractorPitchError, ValueError):
    """A manoeuvre definition (built-in name or YAML file) is invalid."""


class BagError(TractorPitchError, OSError):
    """A rosbag2 bag is missing, truncated, unreadable or carries no usable topic."""


class DamagedBagError(BagError):
    """A recording is damaged (cut short, no metadata) and damage was not to be tolerated."""
