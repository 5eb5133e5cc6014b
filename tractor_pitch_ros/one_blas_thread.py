"""
Importing this module keeps numpy's BLAS on one thread unless the user chose otherwise.

The estimator's matrices are 22 x 22: BLAS threads only add hand-offs there (a third more
CPU time per tick, measured), and a node pinned to one core would have them contend for it.
The setting takes effect only before numpy is first imported, so the suite's programs
(``tractor-pitch``, the nodes, the benchmarks) import this module first; importing the
library itself leaves the environment alone.
"""

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
