"""One episode of the tracking env as single.py's TrackingEnv and vector.py's batch both run it: the
reference and the plant's draws a block at a time (memory holds one block whatever the episode's length),
the measures fed in chunks of FEED_ROWS and summed at the end, the observation, and the reward's cost.
Episode holds the methods; the state they read (k, n, q, the block, the measures) is the env's."""

import numpy as np
from numba import njit

from neuralpd.pipeline import loop
from neuralpd.pipeline.experiment import times
from neuralpd.spec import timing
from neuralpd.trajectories.registry import reference, velocity


def spec_of(spec):
    """A validated Spec from a path, a mapping or a Spec (spec.load.spec_from, imported when first needed)."""
    from neuralpd.spec.load import spec_from

    return spec_from(spec)


# m/s: the Cartesian action's bound by default: no built-in controller reaches it on the shipped configs (MNPD's
# tanh output stays below 1 m/s), and it is the [-1, 1] learners want
U_MAX = 1.0
BOUND = 1.0e3  # m, m/s, rad: the finite bound of an observation nothing physical bounds (a workspace is metres)
FEED_ROWS = (
    1000  # steps per feed of the measures (the vector env's too: the same chunks give the same sums, bit for bit)
)


@njit(cache=True)
def into_rows(rows_e, rows_t, rows_u, rows_qdot, i, error, t, u, qdot):
    """The step's row into the block the measures are fed (one compiled call for four numpy writes)."""
    rows_e[i] = error
    rows_t[i] = t
    rows_u[i] = u
    rows_qdot[i] = qdot


@njit(cache=True)
def cost(error, u, weights, effort):
    """w . error^2 + effort |u|^2: the reward's cost on the error after the step."""
    total = 0.0
    for a in range(3):
        total += weights[a] * error[a] * error[a]
    if effort != 0.0:  # 0 * inf would be NaN for a huge action
        total += effort * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    return total


@njit(cache=True)
def inside(q, low, high):
    """q within the observation's bounds (the plant's own q is what moves)."""
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        out[i] = min(max(q[i], low[i]), high[i])
    return out


class Episode:
    """The episode's blocks, feeds, summary and observations over the state a TrackingEnv keeps: what the
    vector env drives on each of its sub-envs."""

    def drop_measures(self) -> None:
        if self.measures is not None:  # an episode left unfinished: its spill, if any, goes
            self.measures.close()
            self.measures = None
            self.spill_path.unlink(missing_ok=True)

    def block_row(self, k: int) -> int:
        """Step k's row in the current block, the next block made first when k has left this one (steps
        come in order, so memory holds one block whatever the episode's length)."""
        if k >= self.block_end and self.block_end < self.n:
            spec, start = self.episode_spec, self.block_end
            size = min(self.BLOCK_STEPS, self.n - start)
            shared = self.reference_blocks
            if shared is not None and start in shared:  # the vector env's sub-envs: one spec, one reference
                self.t, self.x_ref, self.xdot_ref, self.dts = shared[start]
            else:
                self.t = times(spec, start, size)
                self.x_ref = reference(self.t, spec.trajectory)
                self.xdot_ref = velocity(self.t, spec.trajectory)  # as a v2 controller's Observation has it
                self.dts = timing.step_lengths(spec.timing, spec.dt, start, size)
                if shared is not None:
                    while len(shared) >= 8:  # the few blocks the sub-envs are in (the oldest goes first)
                        shared.pop(next(iter(shared)))
                    shared[start] = (self.t, self.x_ref, self.xdot_ref, self.dts)
            self.plant = self.source.block(size)
            self.block_start, self.block_end = start, start + size
        return k - self.block_start

    def observe(self) -> dict:
        k = self.block_row(min(self.k, self.n - 1))
        x, self.J, measured = loop.measure(
            self.kin, self.q, self.plant, k, self.observed
        )  # the Python loop's own reading
        self.x, self.e = measured, self.x_ref[k] - measured  # what a controller sees: the measured position
        self.error = self.x_ref[k] - x  # what the run's summary measures: the true one
        return self.observation_at(k)

    def observation_at(self, k: int, t=None, x_ref=None, xdot_ref=None) -> dict:
        t = float(self.t[k]) if t is None else t
        x_ref = self.x_ref[k] if x_ref is None else x_ref
        xdot_ref = self.xdot_ref[k] if xdot_ref is None else xdot_ref
        q = inside(self.q, *self.q_bounds)
        if self.observation_kind == "default":
            return {"e": self.e.copy(), "x_ref": x_ref.copy(), "xdot_ref": xdot_ref.copy(), "q": q, "t": np.array([t])}
        if self.memory:
            return {
                "e": self.e.copy(),
                "e_int": self.e_int.copy(),
                "e_prev": self.e_prev.copy(),
                "x_ref": x_ref.copy(),
                "xdot_ref": xdot_ref.copy(),
                "q": q,
                "t": np.array([t]),
            }
        return {
            "t": np.array([t]),
            "dt": np.array([float(self.dts[min(k, len(self.dts) - 1)])]),
            "e": self.e.copy(),
            "x": np.clip(self.x, -BOUND, BOUND),
            "x_ref": x_ref.copy(),
            "xdot_ref": xdot_ref.copy(),
            "q": q,
            "J": np.clip(self.J, -BOUND, BOUND),
        }

    def record_step(self, row: int, u, qdot) -> None:
        """The step's error (the one its action answered: the step's own), time, command and rates into
        the block the measures are fed."""
        i, r = self.filled, self.rows
        into_rows(r["e"], r["t"], r["u"], r["qdot"], i, self.error, float(self.t[row]), u, qdot)
        if self.limits:
            r["limited"][i] = bool(self.saturated.any() or self.at_limit.any())
        if self.dynamics is not None:
            r["tau"][i], r["qvel"][i], r["tau_limited"][i] = (
                self.dynamics.tau,
                self.dynamics.qvel,
                self.dynamics.limited,
            )
        self.filled += 1
        if self.filled == len(r["t"]):
            self.feed_measures()

    def feed_measures(self) -> None:
        n, r = self.filled, self.rows
        if n:
            torques = None if self.dynamics is None else (r["tau"][:n], r["qvel"][:n], r["tau_limited"][:n])
            # contiguous copies where the rows are a vector env's strided views (numpy's sums of the same
            # numbers along a strided axis take other paths)
            c = np.ascontiguousarray
            self.measures.update(
                c(r["e"][:n]),
                c(r["t"][:n]),
                c(r["u"][:n]),
                c(r["qdot"][:n]),
                c(r["limited"][:n]) if self.limits else None,
                torques,
            )
        self.filled = 0

    def finish_summary(self) -> dict:
        self.feed_measures()
        summary = self.measures.finish()
        self.measures = None
        return summary

    def after_last_step(self, row: int) -> dict:
        """The observation after the episode's last action: the pose at t_n + dt, its true error against
        the reference there (one sample past the run's, which its measures never see)."""
        t = np.array([float(self.t[row] + self.dts[row])])
        x_ref = reference(t, self.episode_spec.trajectory)[0]
        xdot_ref = velocity(t, self.episode_spec.trajectory)[0]
        x, self.J = self.kin.fk_and_jacobian(self.q)
        self.x, self.error = x, x_ref - x
        self.e = self.error.copy()  # no draw past the run: the true error
        return self.observation_at(row, float(t[0]), x_ref, xdot_ref)
