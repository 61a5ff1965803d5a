"""The controller kinds. A new built-in kind is one file (its spec model, initial state, compiled
step, label and weight names) and one line in BUILTIN; user kinds come from plugins.

Contract of a built-in module: KIND, LABEL, Spec (pydantic, `kind: Literal[KIND]`), n_weights(spec),
weight_names(spec), initial(spec, weights) -> (params, state) arrays, W0 (first weight column of the
state), step(params, state, e, u) compiled with numba, and initial_weights(spec) when its weights are
given by the spec rather than drawn.
"""

from numba import literal_unroll, njit

from neuralpd.contracts import ControllerKind, check_kinds
from neuralpd.controllers import mnpd, pid, snapid, snpd
from neuralpd.core.numba_cache import quiet_first_class_functions

BUILTIN = (pid, snapid, snpd, mnpd)  # the compiled step's kind code is the position here
check_kinds(BUILTIN, ControllerKind)
BY_KIND = {m.KIND: m for m in BUILTIN}
CODES = {m.KIND: i for i, m in enumerate(BUILTIN)}
_STEPS = tuple(m.step for m in BUILTIN)

quiet_first_class_functions()


@njit(cache=True)
def controller_step(kind, params, state, e, u):
    """Advance the built-in controller of code `kind` one step: reads e (3,), writes u (3,), updates state."""
    i = 0
    for step in literal_unroll(_STEPS):
        if i == kind:
            step(params, state, e, u)
        i += 1


def label(kind: str) -> str:
    """The method's name as the paper's tables print it (plugins: their kind)."""
    return BY_KIND[kind].LABEL if kind in BY_KIND else kind
