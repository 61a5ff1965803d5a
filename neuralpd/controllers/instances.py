"""A controller for one run: parameters and state, called once per step with e, returning u."""

import numba
import numpy as np

from neuralpd.contracts import Observation, observes
from neuralpd.controllers import compiled
from neuralpd.controllers.registry import BY_KIND, CODES, controller_step
from neuralpd.errors import one_line
from neuralpd.plugins import raised


class PluginStepError(RuntimeError):
    """A plugin's step misbehaved (raised, or returned something that is not a (3,) vector); the
    message is one line (it becomes the run's reason)."""

    def __init__(self, message: str):
        super().__init__(one_line(message))


class BuiltinController:
    """Holds a built-in controller's parameter and state arrays; the step is the compiled one."""

    def __init__(self, spec, weights: np.ndarray):
        module = BY_KIND[spec.kind]
        self.kind = CODES[spec.kind]
        self.n_weights = module.n_weights(spec)
        self.weight_names = module.weight_names(spec)
        self.params, self.state = module.initial(spec, weights)
        self.weights_at = module.W0

    @property
    def weights(self) -> np.ndarray:
        """(3, n_weights) adaptive weights, rows x, y, z (empty for fixed-gain controllers)."""
        return self.state[:, self.weights_at : self.weights_at + self.n_weights].copy()

    def __call__(self, e: np.ndarray) -> np.ndarray:
        u = np.empty(3)
        controller_step(self.kind, self.params, self.state, np.ascontiguousarray(e, dtype=np.float64), u)
        return u


def plugin_weights(obj) -> np.ndarray | None:
    w = getattr(obj, "weights", None)
    return None if w is None else np.asarray(w, dtype=np.float64)


class PluginController:
    """A user's controller object behind the same interface; every output is checked."""

    def __init__(self, instance, kind: str):
        self.instance = instance
        self.observes = observes(type(instance))
        w = plugin_weights(instance)
        if w is not None and (w.ndim != 2 or w.shape[0] != 3):
            raise PluginStepError(f"weights has shape {w.shape}, expected (3, n)")
        self.n_weights = 0 if w is None else w.shape[1]
        self.weight_names = [str(i) for i in range(1, self.n_weights + 1)]

    @property
    def weights(self) -> np.ndarray:
        if not self.n_weights:
            return np.zeros((3, 0))
        w = plugin_weights(self.instance)
        if w is None or w.shape != (3, self.n_weights):
            raise PluginStepError(
                f"weights changed shape to {None if w is None else w.shape}, expected (3, {self.n_weights})"
            )
        return w.copy()

    def __call__(self, e: np.ndarray, observation=None) -> np.ndarray:
        """u for this step: step(e) (contract v1), or step(observation) (v2) when the class observes."""
        try:
            if self.observes:
                u = self.instance.step(observation if observation is not None else _bare(e))
            else:
                u = self.instance.step(np.array(e, dtype=np.float64))
        except (Exception, SystemExit) as exc:
            raise PluginStepError(f"step {raised(exc)}") from None
        try:
            u = np.asarray(u, dtype=np.float64)
        except (TypeError, ValueError):
            raise PluginStepError(f"step returned {type(u).__name__}, not an array of 3 numbers") from None
        if u.shape != (3,):
            raise PluginStepError(f"step returned shape {u.shape}, expected (3,)")
        return u


class CompiledController:
    """A compiled plugin's state between steps and blocks (controllers/compiled.py): the compiled loop
    calls `step` itself, the Python loop and the probe through __call__, which checks every output."""

    observes = True  # a compiled step always takes the Observation

    def __init__(self, cls, params, rng: np.random.Generator, dt: float, kind: str):
        self.step = compiled.step_of(cls)
        try:
            state = cls().init(params, rng, dt)
        except (Exception, SystemExit) as exc:
            raise PluginStepError(f"{cls.__name__}().init(params, rng, dt) {raised(exc)}") from None
        self.weights_in_state = bool(getattr(cls, "weights_in_state", False))
        try:
            self.state = compiled.check_state(state, f"{cls.__name__}.init")
            self.n_weights = compiled.state_weights(state, cls.__name__) if self.weights_in_state else 0
        except ValueError as exc:
            raise PluginStepError(str(exc)) from None
        self.state_type = numba.typeof(self.state)
        self.weight_names = [str(i) for i in range(1, self.n_weights + 1)]

    @property
    def weights(self) -> np.ndarray:
        return self.state[0].copy() if self.weights_in_state else np.zeros((3, 0))

    def __call__(self, e, observation=None) -> np.ndarray:
        """One step from Python: u; the state advances."""
        try:
            out = self.step(self.state, observation if observation is not None else _bare(e))
        except numba.core.errors.NumbaError as exc:
            raise PluginStepError(f"step does not compile: {compiled.numba_line(exc)}") from None
        except (Exception, SystemExit) as exc:
            raise PluginStepError(f"step {raised(exc)}") from None
        if not (isinstance(out, tuple) and len(out) == 2):
            raise PluginStepError(f"step returned {type(out).__name__}, expected (state, u)")
        state, u = out
        try:
            compiled.check_state(state, "step")
        except ValueError as exc:
            raise PluginStepError(str(exc)) from None
        if numba.typeof(state) != self.state_type:
            raise PluginStepError(
                f"step returned a state of {numba.typeof(state)}, but init gave {self.state_type}; "
                f"numba needs the same types"
            )
        if not isinstance(u, np.ndarray) or u.dtype != np.float64 or u.shape != (3,):
            found = f"{u.dtype} array {u.shape}" if isinstance(u, np.ndarray) else type(u).__name__
            raise PluginStepError(f"step returned u as {found}, expected a float64 array (3,)")
        self.state = state
        return u


def _bare(e) -> Observation:
    """The observation of a probe call (e only; the rest zeros), for a v2 controller's first check."""
    z = np.zeros(3)
    return Observation(0.0, 0.0, np.array(e, dtype=np.float64), z, z, z, np.zeros(0), np.zeros((3, 0)))


def instantiate(spec, rng: np.random.Generator, dt: float, weights: np.ndarray | None):
    """The controller of a controller spec: built-in (with its initial weights) or plugin (resolved)."""
    if spec.kind in BY_KIND:
        return BuiltinController(spec, weights)
    if compiled.is_compiled(spec._cls):
        return CompiledController(spec._cls, spec._params, rng, dt, spec.kind)
    try:
        instance = spec._cls(spec._params, rng, dt)
    except (Exception, SystemExit) as exc:
        raise PluginStepError(f"{spec._cls.__name__}(params, rng, dt) {raised(exc)}") from None
    return PluginController(instance, spec.kind)
