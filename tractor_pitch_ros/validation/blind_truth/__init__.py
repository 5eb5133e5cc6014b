"""
The blind truth: an independent validation truth model of the paper's tractor (issue #13).

Written from the paper (Gobbi, Mastinu, Previati 2014), DESIGN-NOTES sections 2-4 and 7 and
the vehicle YAML only, without reading the project's estimator or simulator. It imports
numpy, scipy, yaml and rosbags, never the project's core or sim. Run it as
``python -m tractor_pitch_ros.validation.blind_truth --out DIR``; docs/validation.md has
its equations and how it differs.
"""

from tractor_pitch_ros.validation.blind_truth.run import generate
from tractor_pitch_ros.validation.blind_truth.vehicle import BlindTruthError, Scenario

__all__ = ['BlindTruthError', 'Scenario', 'generate']
