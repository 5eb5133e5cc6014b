"""``python -m tractor_pitch_ros.cli``."""

import sys

from tractor_pitch_ros.cli import main

sys.exit(main())
