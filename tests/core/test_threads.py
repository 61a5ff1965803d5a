"""neuralpd gives OpenBLAS one thread unless the user chose a number: read back from OpenBLAS itself."""

import os
import subprocess
import sys

import pytest

ASK_OPENBLAS = """
import glob, ctypes, os, sys
{first}
import numpy
libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs", "libscipy_openblas*"))
if not libs:
    sys.exit(3)
print(ctypes.CDLL(libs[0]).scipy_openblas_get_num_threads64_())
"""


def openblas_threads(first: str, **env) -> int:
    environment = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"} | env
    done = subprocess.run(
        [sys.executable, "-c", ASK_OPENBLAS.format(first=first)], capture_output=True, text=True, env=environment
    )
    if done.returncode == 3:
        pytest.skip("this numpy does not bundle OpenBLAS (an MKL build, say): nothing to ask")
    assert done.returncode == 0, done.stderr
    return int(done.stdout)


def test_neuralpd_loaded_first_gives_blas_one_thread_and_keeps_the_users_number():
    assert openblas_threads("import neuralpd", OPENBLAS_NUM_THREADS="2") == 2
    assert openblas_threads("import neuralpd") == 1
    if (os.cpu_count() or 1) > 1:  # the default it replaces: a thread per core
        assert openblas_threads("") > 1
