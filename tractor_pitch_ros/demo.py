"""``make demo``: the suite's main job on the built-in paper tractor.

Part 1 prints the paper's Tables 2-4 side by side with what the core computes from the shipped
configuration. (Part 2, the end-to-end run over DDS, is added by the estimator node's work.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from tractor_pitch_ros import paper
from tractor_pitch_ros.config import load_params, shipped_config_path
from tractor_pitch_ros.core.errors import TractorPitchError


def print_paper_tables() -> None:
    """Part 1: the paper's tables against the core's formulas."""
    print(f'Paper tractor: {shipped_config_path()}\n')
    print(paper.comparison_report(load_params()))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; ``--out`` is where its files go."""
    parser = argparse.ArgumentParser(prog='make demo', description=__doc__)
    parser.add_argument('--out', type=Path, default=Path('out/demo'))
    args = parser.parse_args(argv)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        print_paper_tables()
    except TractorPitchError as err:
        print(f'demo: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
