"""
Fault-injection script: the long cases against a real ``pitch_estimator`` process.

Simulates the paper's 4x4 -0.5 g braking run into a bag, starts the node (loopback DDS, its
own domain), publishes the bag's inputs at their recorded rates, looped, with every scripted
fault of :func:`~tractor_pitch_ros.nodes.fault_injection.standard_faults` (``long``: also
stamps 100 s ahead and 10 s back for 3 s, a 10x overload for 3 s), and prints the fault
table (scenario, expected, observed, the longest callback the node reported in the fault's
windows), then the bad parameter files::

    python bench/faults.py [--short] [--out DIR]
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the node runs; before numpy
import argparse
import os
import sys
import tempfile
from pathlib import Path

from tractor_pitch_ros.demo import simulate
from tractor_pitch_ros.nodes import fault_injection


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--short', action='store_true', help='the fast cases only')
    parser.add_argument('--out', type=Path, default=None, help='keep files here')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        bag = simulate(out / 'sim')
        run = fault_injection.run_faults(bag, out, fault_injection.standard_faults(
            long=not args.short), gap_s=0.5, spaced=True)
        print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
        print(fault_injection.table(run.outcomes))
        print(f'node exit status {run.exit_status}; traceback in its log: '
              f'{"yes" if "Traceback" in run.log else "no"}')
        print('replies to the invalid parameter changes:')
        for reply in run.replies:
            print(f'  {reply}')
        print('bad parameter files:')
        for case, expected, observed, ok in fault_injection.bad_parameter_files(out):
            print(f'  {case}: expected {expected}; observed {observed}; '
                  f'{"yes" if ok else "NO"}')
    return 0  # a benchmark reports; it does not fail the run


if __name__ == '__main__':
    sys.exit(main())
