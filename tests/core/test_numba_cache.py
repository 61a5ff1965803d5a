"""core/numba_cache.py: the registries' first-class-function warning stays quiet, in numba's own wording."""

import subprocess
import sys

WARN_AS_NUMBA_DOES = """
import warnings
from numba.core.errors import NumbaExperimentalFeatureWarning
from neuralpd.core.numba_cache import quiet_first_class_functions
quiet_first_class_functions()
# numba builds the warning from its plain text and highlights it for the terminal (ESC[1m ... ESC[0m)
warnings.warn(NumbaExperimentalFeatureWarning("First-class function type feature is experimental"))
warnings.warn(NumbaExperimentalFeatureWarning("another experimental feature"))
"""


def test_the_first_class_function_warning_is_quiet_as_numba_words_it_and_others_are_not():
    done = subprocess.run([sys.executable, "-W", "default", "-c", WARN_AS_NUMBA_DOES], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "First-class" not in done.stderr
    assert "another experimental feature" in done.stderr
