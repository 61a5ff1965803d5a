"""One BLAS thread per process unless the user asks for more.

neuralpd's numpy work is on small matrices (3 x 8 Jacobians) and on vectors of a log's length, where a
BLAS thread pool does not pay. OpenBLAS's threads spin between calls, and beside another busy
process (a sweep's workers, the test suite's, torch) they take the cores from the work: identify then
spends most of its CPU time in those threads (docs/design/performance.md).
OpenBLAS reads its variable when numpy loads, so this runs first in neuralpd/__init__. A variable the
user set is kept, and a process that loaded numpy before neuralpd keeps its pool.
"""

import os

BLAS_THREADS = "OPENBLAS_NUM_THREADS"


def one_blas_thread() -> None:
    os.environ.setdefault(BLAS_THREADS, "1")
