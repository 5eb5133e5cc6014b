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
    """A measurement is malformed: NaN where a value is required, wrong names or lengths."""


class ManoeuvreError(TractorPitchError, ValueError):
    """A manoeuvre definition (built-in name or YAML file) is invalid."""


class BagError(TractorPitchError, OSError):
    """A rosbag2 bag is missing, truncated, unreadable or carries no usable topic."""
