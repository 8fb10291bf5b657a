"""Online MNN look-ahead for every rogue vehicle, stepped with the simulation, with live accuracy.

One `OnlinePredictor` owns the memory state of every tracked rogue vehicle as batched arrays (one
row of the predictor's `(n_vehicles, ...)` state per vehicle and phase, see below). At every
observation it feeds each vehicle's newly observed position difference into its running state
with one `mnn_step` call for all vehicles, rolls a copy of the state forward over the horizon
(the running state is never touched by the roll-out) and turns the predicted differences into
world-frame positions: last observed position + cumulative sum.

Rates. Observations arrive once per env step, every `obs_dt = 1 / policy_frequency` seconds; the
network was trained at `params.dt`. The look-ahead is always reported on the observation grid
(`obs_dt`, `obs_dt * 2`, ..., horizon; 100 points for 5 s at 20 Hz):
- same rate: one state per vehicle, fed every observation, rolled out at that rate;
- weights coarser by an integer factor k (e.g. NGSIM weights, 10 Hz, in the 20 Hz simulator): k
  "phase" states per vehicle. Observation i feeds phase i mod k with the difference over k
  observations, p(i) - p(i - k), so every phase sees a proper sequence at the weights' rate, and
  each observation still yields a fresh look-ahead starting at the newest position. The roll-out
  runs at the weights' rate and is linearly interpolated onto the observation grid (exact for
  straight constant-speed motion).
- weights finer by an integer factor s (e.g. 20 Hz weights with policy_frequency 10): each
  observed difference is split into s equal sub-differences (the path between two observations is
  taken as straight), the roll-out runs s times as many steps, every s-th point is reported.
Any other ratio is refused (ConfigError naming both rates).

Horizon networks (`MNNParams.kind == "horizon"`, docs/mnn.md) read each rogue's traffic context
as well: `update` gathers the kinematics of every vehicle on the road once (the fields of
envs.snapshot's traffic snapshot, `road_kinematics`) and computes the context of every rogue at
once (predictor.context.frame_context); their look-ahead is the last output of the step just fed
(the whole horizon at once), not a roll-out.

Vehicles are tracked by `vehicle_id`: a new id gets a fresh state (warmed up with its first
difference, `params.warmup` presentations, as in training), an id that leaves the road frees its
slot, and a recycled vehicle has a new id, so states never mix. A vehicle is *ready* once it has
`history` seconds of observations, counted as predictor.windows counts a window's history (3 s =
60 positions at 20 Hz, 30 at 10 Hz): at that moment its look-ahead equals the weights' own
offline forecast (`mnn_forecast`) from those positions (tests/test_online.py). Before that it is
tracked and its state runs, but it has no look-ahead: `ready` is False and its rows of `positions`
hold its current position at every offset (a stand-in that stays inside the scene; always use
`ready`). No NaN is ever reported, so infos compare equal under gymnasium's determinism checks.
After readiness the memory keeps running (the deployment the paper describes): it is not
restarted per 3 s window as in the offline evaluation, so later look-aheads depend on everything
the vehicle did since it was first seen.

Live accuracy: every ready vehicle's look-ahead at 1..5 s (and a constant-velocity prediction on
the same vehicle, from the last observed difference) waits in a ring buffer until its horizon has
passed, then is compared with where the vehicle really is. Running RMSE (field convention:
sqrt of the mean squared displacement error over all predictions that matured) per horizon since
the last reset; None in `accuracy()` until a prediction at that horizon has matured. Predictions
of a vehicle that leaves the road before its horizon are dropped.

Memory is bounded: per-slot ring buffers of fixed length (no list grows with time); the number of
slots grows only with the largest number of rogue vehicles on the road at once.
"""

from __future__ import annotations

import difflib
import functools
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import chain
from typing import Any

import numpy as np

from roguesim.envs.array_road import ArrayRoad
from roguesim.envs.errors import ConfigError
from roguesim.envs.traffic_arrays import (
    F_HEADING,
    F_SPEED,
    F_X,
    F_Y,
    I_KIND,
    I_LANE,
    I_VID,
    KIND_CODE,
)
from roguesim.predictor import (
    MNNParams,
    MNNState,
    PredictorError,
    load_weights,
    mnn_prime,
    mnn_step,
)
from roguesim.predictor.context import frame_context
from roguesim.predictor.kernel_cache import numba_cache_dir
from roguesim.predictor.kernels import BACKENDS, horizon_positions, mnn_step_rows, rollout_positions
from roguesim.predictor.mnn import horizon_offsets

__all__ = [
    "OnlinePredictor",
    "Predictions",
    "configured_predictor",
    "prediction_settings",
    "rollout_positions",
]

HORIZONS_S = (1.0, 2.0, 3.0, 4.0, 5.0)
# Observation grids and weight rates are compared with this relative tolerance (0.05 s vs 1/20).
_RATE_TOL = 1e-6
# "No prediction parked here": far below any step number minus a horizon.
_NEVER = np.iinfo(np.int64).min


def default_prediction_config() -> dict:
    """The scenario's default `config["prediction"]`: enabled, packaged default weights."""
    return {
        "enabled": True,
        "weights": None,  # None: the packaged default (predictor.load_weights(None)); a name or a path
        "horizon": 5.0,  # look-ahead [s]
        "history": 3.0,  # observed history a vehicle needs before it gets a look-ahead [s]
        "accuracy": True,  # keep predictions until their horizon and score them (live RMSE)
        # "numba": compiled step and roll-out (fast); "numpy": the NumPy reference of both
        # (predictor.mnn_rollout), the same numbers (the step to the bit), slower.
        "backend": "numba",
    }


def prediction_settings(value: Any) -> dict | None:
    """`config["prediction"]` -> complete settings (defaults filled in), or None when disabled.

    None or False disable prediction; True means the defaults; a mapping is merged over them.
    """
    if value is None or value is False:
        return None
    defaults = default_prediction_config()
    if value is True:
        return defaults
    if not isinstance(value, Mapping):
        raise ConfigError(f"config key 'prediction' = {value!r}: expected a mapping, true, false or null")
    for key in value:
        if key not in defaults:
            near = difflib.get_close_matches(str(key), list(defaults), n=1, cutoff=0.5)
            hint = f"; did you mean 'prediction.{near[0]}'?" if near else ""
            raise ConfigError(f"unknown config key 'prediction.{key}'{hint}")
    settings = {**defaults, **value}
    if not isinstance(settings["enabled"], bool):
        raise ConfigError(
            f"config key 'prediction.enabled' = {settings['enabled']!r}: expected true or false"
        )
    if not settings["enabled"]:
        return None
    for key in ("horizon", "history"):
        v = settings[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"config key 'prediction.{key}' = {v!r}: expected a positive number of seconds")
        settings[key] = float(v)
    if not isinstance(settings["accuracy"], bool):
        raise ConfigError(
            f"config key 'prediction.accuracy' = {settings['accuracy']!r}: expected true or false"
        )
    if settings["backend"] not in BACKENDS:
        raise ConfigError(
            f"config key 'prediction.backend' = {settings['backend']!r}: expected one of {BACKENDS}"
        )
    w = settings["weights"]
    if w is not None and not isinstance(w, (str, os.PathLike)):
        raise ConfigError(
            f"config key 'prediction.weights' = {w!r}: expected null, a packaged name or a path"
        )
    return settings


def load_prediction_weights(weights: str | os.PathLike | None) -> MNNParams:
    """predictor.load_weights, its PredictorError turned into a ConfigError naming the config key."""
    try:
        return load_weights(weights)
    except PredictorError as exc:
        if weights is None:
            raise ConfigError(
                f"config key 'prediction.weights' = null (the packaged default): {exc}; "
                f"name other weights, e.g. {{'prediction': {{'weights': 'ngsim'}}}}, or "
                f"disable prediction with {{'prediction': {{'enabled': False}}}}"
            ) from None
        raise ConfigError(f"config key 'prediction.weights' = {os.fspath(weights)!r}: {exc}") from None


# ---- the online predictor ----------------------------------------------------------------------


@dataclass(frozen=True)
class Predictions:
    """The look-ahead of the current step: one row per tracked rogue vehicle (road order)."""

    time: float  # simulation time of the observation [s]
    ids: np.ndarray  # (n,) int64 vehicle ids
    ready: np.ndarray  # (n,) bool: has `history` seconds of observations
    observed: np.ndarray  # (n, 2) current world positions [m]
    positions: np.ndarray  # (n, N, 2) predicted world positions at offsets; not ready: the current one
    offsets: np.ndarray  # (N,) seconds ahead of `time` of each predicted point

    def as_dict(self) -> dict:
        """The `info["predictions"]` form (plain dict of arrays)."""
        return {
            "time": self.time,
            "ids": self.ids,
            "ready": self.ready,
            "observed": self.observed,
            "positions": self.positions,
            "offsets": self.offsets.copy(),
        }


def _rate_plan(weights_dt: float, obs_dt: float) -> tuple[int, int]:
    """(phases k, sub-steps s): weights k times coarser, or s times finer, than the observations."""
    ratio = weights_dt / obs_dt
    k = round(ratio)
    if k >= 1 and abs(ratio - k) <= _RATE_TOL * max(ratio, 1.0):
        return k, 1
    s = round(1.0 / ratio)
    if s >= 2 and abs(1.0 / ratio - s) <= _RATE_TOL * s:
        return 1, s
    raise ConfigError(
        f"config key 'prediction.weights': the weights' dt {weights_dt:g} s and the observation step "
        f"{obs_dt:g} s (1 / policy_frequency) are not whole multiples of one another"
    )


def _whole_steps(seconds: float, dt: float, key: str) -> int:
    n = round(seconds / dt)
    if n < 1 or abs(n * dt - seconds) > _RATE_TOL * max(seconds, dt):
        raise ConfigError(
            f"config key {key!r} = {seconds:g}: not a whole number of {dt:g} s observation steps"
        )
    return int(n)


def road_kinematics(env: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ids, positions (n, 2), vx, lane, is_rogue) of every vehicle, as envs.snapshot defines them.

    The fields of `traffic_snapshot` the context needs, gathered in one pass (the full snapshot
    also builds strings and neighbour links: about 240 us for 100 vehicles against about 60 us);
    tests/test_online.py checks them equal to the snapshot's.
    """
    rows, _ = _kinematics_rows(env)
    return rows[:, 4].astype(np.int64), rows[:, :2], rows[:, 2], rows[:, 3].astype(np.int64), rows[:, 5] != 0


def _kinematics_rows(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """x, y, vx, lane, id, is_rogue of every vehicle (n, 6) and the rows of the rogue ones."""
    if isinstance(env.road, ArrayRoad):
        t = env.road.traffic
        live = t.alive_rows()
        # NumPy's cos, as the snapshot computes vx; the table is read by one compiled pass.
        cos_h = np.cos(t.f[live, F_HEADING])
        rows, rogue = np.empty((len(live), 6)), np.empty(len(live), np.int64)
        n_rogue = _compiled_kinematics()(t.f, t.i, live, cos_h, KIND_CODE["normal"], rows, rogue)
        return rows, rogue[:n_rogue]
    rows = _object_rows(env.road.vehicles)
    return rows, np.flatnonzero(rows[:, 5])


@functools.cache
def _compiled_kinematics() -> Callable:
    """`_kinematics_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_kinematics_kernel)


def _kinematics_kernel(f, i, live, cos_h, normal, rows, rogue):  # noqa: ANN001, ANN202
    """The array engine's rows of `_object_rows` (vx = speed * cos(heading), ids and lanes as
    floats, as np.stack made them) and the rogue rows (not "normal", not the ego row 0)."""
    n_rogue = 0
    for r in range(live.shape[0]):
        row = live[r]
        is_rogue = i[row, I_KIND] != normal and row != 0  # the ego row drives as "normal"
        rows[r, 0], rows[r, 1] = f[row, F_X], f[row, F_Y]
        rows[r, 2] = f[row, F_SPEED] * cos_h[r]
        rows[r, 3], rows[r, 4] = float(i[row, I_LANE]), float(i[row, I_VID])
        rows[r, 5] = 1.0 if is_rogue else 0.0
        if is_rogue:
            rogue[n_rogue] = r
            n_rogue += 1
    return n_rogue


def _object_rows(vehicles: list) -> np.ndarray:
    """x, y, vx, lane, id, is_rogue of highway-env vehicles."""
    n = len(vehicles)
    return np.fromiter(
        chain.from_iterable(
            (
                v.position[0],
                v.position[1],
                v.speed * math.cos(v.heading),
                v.lane_index[2] if v.lane_index else -1,
                getattr(v, "vehicle_id", -1),
                getattr(v, "is_rogue", False),
            )
            for v in vehicles
        ),
        dtype=np.float64,
        count=6 * n,
    ).reshape(n, 6)


class OnlinePredictor:
    """Batched MNN memory states of every tracked rogue vehicle, stepped once per observation."""

    def __init__(
        self,
        params: MNNParams,
        obs_dt: float,
        *,
        horizon: float = 5.0,
        history: float = 3.0,
        accuracy: bool = True,
        backend: str = "numba",
        settings: Mapping | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"config key 'prediction.backend' = {backend!r}: expected one of {BACKENDS}")
        if not (isinstance(obs_dt, (int, float)) and math.isfinite(obs_dt) and obs_dt > 0):
            raise ConfigError(f"online predictor: observation step {obs_dt!r} s, expected a positive number")
        self.params = params
        self.obs_dt = float(obs_dt)
        self.horizon = float(horizon)
        self.history = float(history)
        self.backend = backend
        self.accuracy_enabled = bool(accuracy)
        # The settings this object was built from (None when built by hand): the env rebuilds the
        # predictor when config["prediction"] changes and leaves a hand-made one alone.
        self.settings = dict(settings) if settings is not None else None
        self.phases, self.substeps = _rate_plan(params.dt, self.obs_dt)
        self.n_out = _whole_steps(self.horizon, self.obs_dt, "prediction.horizon")
        self.n_history = _whole_steps(self.history, self.obs_dt, "prediction.history")
        if self.n_history < self.phases + 1:
            raise ConfigError(
                f"config key 'prediction.history' = {self.history:g}: shorter than two samples "
                f"at the weights' rate ({params.dt:g} s)"
            )
        self.offsets = np.arange(1, self.n_out + 1) * self.obs_dt
        self.offsets.setflags(write=False)
        k, s = self.phases, self.substeps
        if k > 1:
            # Roll-out at the weights' rate, interpolated onto the observation grid.
            self._roll_steps = -(-self.n_out // k)
            j = np.arange(1, self.n_out + 1)
            self._lo = j // k
            self._hi = np.minimum(self._lo + 1, self._roll_steps)
            self._frac = ((j % k) / k)[None, :, None]
        else:
            self._roll_steps = self.n_out * s
        self.horizons_s = tuple(h for h in HORIZONS_S if h <= self.horizon + 1e-9) or (self.horizon,)
        self._h_steps = np.array(
            [_whole_steps(h, self.obs_dt, "prediction.horizon") for h in self.horizons_s]
        )
        self._ring = int(self._h_steps.max()) + 1  # pending predictions live this many observations
        if params.kind == "horizon" and self._roll_steps > params.horizon[-1]:
            raise ConfigError(
                f"config key 'prediction.horizon' = {self.horizon:g}: the weights predict only "
                f"{params.horizon[-1] * params.dt:g} s ahead"
            )
        self._context: np.ndarray | None = None
        # Read once (params are immutable): each property costs about a microsecond per step.
        self._n_in, self._state_size, self._warmup = params.n_inputs, params.state_size, params.warmup
        self._context_inputs = params.context_inputs
        # The compiled path's observation grid: indices into the roll-out and their weights.
        j = np.arange(1, self.n_out + 1)
        if k > 1:
            frac = self._frac.reshape(-1)
            self._grid_plan = (self._lo.astype(np.int64), self._hi.astype(np.int64), 1.0 - frac, frac)
        else:
            self._grid_plan = (s * j, s * j, np.ones(self.n_out), np.zeros(self.n_out))
        self._allocate(0)
        self.reset()

    # ---- construction ------------------------------------------------------------------------

    @classmethod
    def from_settings(cls, settings: Mapping, obs_dt: float) -> OnlinePredictor:
        """Build from complete settings (see prediction_settings); loads the weights."""
        params = load_prediction_weights(settings["weights"])
        return cls(
            params,
            obs_dt,
            horizon=settings["horizon"],
            history=settings["history"],
            accuracy=settings["accuracy"],
            backend=settings["backend"],
            settings=settings,
        )

    def _allocate(self, capacity: int) -> None:
        """Per-slot arrays for `capacity` vehicles (grown by doubling, keeping existing rows)."""
        old = getattr(self, "_capacity", 0)
        D, k, R, J = self.params.state_size, self.phases, self._ring, len(self.horizons_s)
        hist = k + 1  # positions p(i - k) .. p(i)

        def grow(name: str, shape: tuple, fill: float | int, dtype: Any) -> None:
            arr = np.full((capacity, *shape), fill, dtype=dtype)
            if old:
                arr[:old] = getattr(self, name)
            setattr(self, name, arr)

        grow("_state", (k, D), 0.0, np.float64)
        grow("_pos_hist", (hist, 2), 0.0, np.float64)
        grow("_age", (), 0, np.int64)
        grow("_slot_id", (), -1, np.int64)
        grow("_issued", (R,), _NEVER, np.int64)
        grow("_pending", (R, J, 2, 2), 0.0, np.float64)  # (ring, horizon, [MNN, CV], xy)
        self._free = sorted(set(getattr(self, "_free", [])) | set(range(old, capacity)))
        self._capacity = capacity

    def reset(self, env: Any = None) -> None:
        """Forget every vehicle and the running accuracy; with `env`, observe its first positions."""
        self._slot_id[:] = -1
        self._issued[:] = _NEVER
        self._state[:] = 0.0
        self._age[:] = 0
        self._free = list(range(self._capacity))
        self._slots: dict[int, int] = {}
        self._last_ids: bytes | None = None
        self._last_rows = np.zeros(0, dtype=np.int64)
        self._step = -1
        J = len(self.horizons_s)
        self._sse = np.zeros((J, 2))  # squared errors summed per horizon, [MNN, CV]
        self._count = np.zeros(J, dtype=np.int64)
        self._horizon_index = np.arange(J)
        empty = np.zeros(0, dtype=np.int64)
        self.current = Predictions(
            0.0, empty, np.zeros(0, bool), np.zeros((0, 2)), np.zeros((0, self.n_out, 2)), self.offsets
        )
        if env is not None:
            self.update(env)

    # ---- stepping --------------------------------------------------------------------------------

    def update(self, env: Any) -> Predictions:
        """Observe the rogue vehicles of `env` (wrapped or not) and refresh their look-ahead."""
        base = env.unwrapped
        if self._context_inputs:
            # The traffic context of every rogue, from the kinematics of every vehicle on the road.
            rows, idx = _kinematics_rows(base)
            ids, pos, vx, lane = (
                rows[:, 4].astype(np.int64),
                rows[:, :2],
                rows[:, 2],
                rows[:, 3].astype(np.int64),
            )
            context = frame_context(pos[:, 0], lane, vx, idx, self._context_inputs, backend=self.backend)
            return self.observe(ids[idx], pos[idx], float(base.time), context)
        rogues = [v for v in base.road.vehicles if getattr(v, "is_rogue", False)]
        ids = np.fromiter((v.vehicle_id for v in rogues), dtype=np.int64, count=len(rogues))
        pos = np.array([v.position for v in rogues], dtype=np.float64).reshape(len(rogues), 2)
        return self.observe(ids, pos, float(base.time))

    def observe(
        self, ids: np.ndarray, positions: np.ndarray, time: float, context: np.ndarray | None = None
    ) -> Predictions:
        """One observation of the tracked vehicles: ids (n,), world positions (n, 2) at `time`.

        `context` (n, C): the weights' context inputs of each vehicle now (predictor.context), for
        weights that read them.
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        positions = np.asarray(positions, dtype=np.float64).reshape(len(ids), 2)
        C = len(self._context_inputs)
        if C:
            if context is None:
                raise ConfigError(
                    f"online predictor: the weights read context {list(self._context_inputs)}; "
                    f"observe() was given none"
                )
            context = np.asarray(context, dtype=np.float64).reshape(len(ids), C)
        self._context = context
        rows = self._assign_slots(ids)
        self._step += 1
        age = self._age[rows]  # observations already seen of each vehicle (0: first sight)
        if self.backend == "numba":
            ready, out = self._advance_compiled(rows, age, positions)
        else:
            ready, out = self._advance(rows, age, positions)
        self._age[rows] = age + 1
        self.current = Predictions(float(time), ids, ready, positions, out, self.offsets)
        return self.current

    def _advance(
        self, rows: np.ndarray, age: np.ndarray, positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Feed, look ahead and score one observation in NumPy (the reference); (ready, positions)."""
        k, hist = self.phases, self.phases + 1
        self._pos_hist[rows, age % hist] = positions
        self._feed(rows, age, positions)
        ready = age >= self.n_history - 1  # n_history positions seen, this one included
        n_ready = int(np.count_nonzero(ready))
        # Once every vehicle is ready (the usual case) a slice selects them all without copies.
        sel = slice(None) if n_ready == len(rows) else ready
        if n_ready:
            state = MNNState(self._state[rows[sel], age[sel] % k], self.params.sizes)
            if self.params.kind == "horizon":
                grid = self._horizon_positions(state, rows[sel], age[sel], positions[sel])
            else:
                grid = rollout_positions(self.params, state, positions[sel], self._roll_steps, self.backend)
            look = self._to_observation_grid(grid)
        if n_ready == len(rows):
            out = look if n_ready else np.zeros((0, self.n_out, 2))
        else:
            out = np.repeat(
                positions[:, None, :], self.n_out, axis=1
            )  # not ready: the current position as a stand-in
            if n_ready:
                out[ready] = look
        if self.accuracy_enabled:
            self._score(rows, positions)
            if n_ready:
                self._issue(rows[sel], age[sel], positions[sel], look)
        return ready, out

    def _advance_compiled(
        self, rows: np.ndarray, age: np.ndarray, positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """`_advance` in three compiled passes around the network's NumPy calls, equal bit for bit
        (tests/test_online.py): the per-step chain of small array operations cost more than the
        network itself."""
        prepare, look = _compiled_online()
        n, n_in = len(rows), self._n_in
        positions = np.ascontiguousarray(positions)
        context = np.zeros((n, 0)) if self._context is None else np.ascontiguousarray(self._context)
        u, flat, first = np.empty((n, n_in)), np.empty(n, np.int64), np.empty(n, np.bool_)
        ready = np.empty(n, np.bool_)
        r_idx, r_flat, r_last, r_pos = (
            np.empty(n, np.int64),
            np.empty(n, np.int64),
            np.empty((n, 2)),
            np.empty((n, 2)),
        )
        n_fed, n_ready, n_first = prepare(
            self._pos_hist,
            rows,
            age,
            positions,
            context,
            self.phases,
            self.substeps,
            self.n_history,
            u,
            flat,
            first,
            ready,
            r_idx,
            r_flat,
            r_last,
            r_pos,
        )
        table = self._state.reshape(-1, self._state_size)  # a view: rows are slot * k + phase
        if n_fed:
            flat, u = flat[:n_fed], u[:n_fed]
            if self._warmup > 0 and n_first:
                # A phase's first difference: warm up as in training (the reference's own calls).
                idx = np.flatnonzero(first[:n_fed])
                sub = MNNState(table[flat[idx]], self.params.sizes)
                mnn_prime(self.params, sub, u[idx])
                table[flat[idx]] = sub.data
            for _ in range(self.substeps):
                mnn_step_rows(self.params, table, flat, u)
        r_idx, r_flat, r_pos = r_idx[:n_ready], r_flat[:n_ready], r_pos[:n_ready]
        if not n_ready:
            grid = np.zeros((0, self._roll_steps + 1, 2))
        elif self.params.kind == "horizon":
            grid = horizon_positions(self.params, table, r_flat, r_last[:n_ready], r_pos, self._roll_steps)
        else:
            state = MNNState(table[r_flat], self.params.sizes)
            grid = rollout_positions(self.params, state, r_pos, self._roll_steps, self.backend)
        out = np.empty((n, self.n_out, 2))
        look(
            grid,
            r_idx,
            positions,
            self._grid_plan[0],
            self._grid_plan[1],
            self._grid_plan[2],
            self._grid_plan[3],
            self.phases > 1,
            out,
            self.accuracy_enabled,
            rows,
            age,
            self._pos_hist,
            self._step,
            self._h_steps,
            self._pending,
            self._issued,
            self._sse,
            self._count,
        )
        return ready, out

    def _assign_slots(self, ids: np.ndarray) -> np.ndarray:
        """Slot of each id; ids gone from the road free theirs, new ids take a fresh one."""
        key = ids.tobytes()  # exact for int64 ids, and cheaper than np.array_equal
        if key == self._last_ids:
            return self._last_rows  # the same vehicles in the same order as last time
        id_list = ids.tolist()
        present = set(id_list)
        if len(present) != len(id_list):
            raise ConfigError(f"online predictor: duplicate vehicle ids in one observation {id_list}")
        for vid in [v for v in self._slots if v not in present]:
            self._release(self._slots.pop(vid))
        rows = np.empty(len(ids), dtype=np.int64)
        for i, vid in enumerate(id_list):
            slot = self._slots.get(vid)
            if slot is None:
                if not self._free:
                    self._allocate(max(8, 2 * self._capacity))
                slot = self._free.pop(0)
                self._slots[vid] = slot
                self._slot_id[slot] = vid
            rows[i] = slot
        rows.setflags(write=False)
        self._last_ids, self._last_rows = key, rows
        return rows

    def _release(self, slot: int) -> None:
        self._slot_id[slot] = -1
        self._state[slot] = 0.0  # params.new_state: the settled all-zero memory state
        self._age[slot] = 0
        self._issued[slot] = _NEVER
        self._free.append(slot)
        self._free.sort()

    def _feed(self, rows: np.ndarray, age: np.ndarray, positions: np.ndarray) -> None:
        """Feed each vehicle's newest difference into its running state (one mnn_step per sub-step)."""
        k, s, hist = self.phases, self.substeps, self.phases + 1
        fed = age >= k
        n_fed = int(np.count_nonzero(fed))
        if not n_fed:
            return
        if n_fed < len(age):
            rows, age, positions = rows[fed], age[fed], positions[fed]
        f_rows, f_age = rows, age
        phase = f_age % k
        u = positions - self._pos_hist[f_rows, (f_age - k) % hist]
        if s > 1:
            u = u / s
        if self._context is not None:
            u = np.concatenate([u, self._context[fed] if n_fed < len(fed) else self._context], axis=1)
        state = MNNState(self._state[f_rows, phase], self.params.sizes)
        first = f_age < 2 * k  # this phase's first difference: warm up as in training
        if first.any() and self.params.warmup > 0:
            idx = np.flatnonzero(first)
            sub = state.take(idx)
            mnn_prime(self.params, sub, u[idx])
            state.data[idx] = sub.data
        for _ in range(s):
            mnn_step(self.params, state, u)
        self._state[f_rows, phase] = state.data

    def _horizon_positions(
        self, state: MNNState, rows: np.ndarray, age: np.ndarray, positions: np.ndarray
    ) -> np.ndarray:
        """A horizon network's look-ahead (n, steps + 1, 2) at the weights' rate from its last output."""
        k, s, hist = self.phases, self.substeps, self.phases + 1
        u_last = (positions - self._pos_hist[rows, (age - k) % hist]) / s
        y = self.params.denormalise(state.n_L)
        out = np.empty((len(rows), self._roll_steps + 1, 2))
        out[:, 0] = positions
        out[:, 1:] = positions[:, None, :] + horizon_offsets(self.params, u_last, y, self._roll_steps)
        return out

    def _to_observation_grid(self, grid: np.ndarray) -> np.ndarray:
        """Roll-out positions at the weights' rate (index 0 = now) -> the N observation-grid points."""
        k, s = self.phases, self.substeps
        if k > 1:
            return grid[:, self._lo] * (1.0 - self._frac) + grid[:, self._hi] * self._frac
        return grid[:, s::s]

    # ---- live accuracy ---------------------------------------------------------------------------

    def _issue(self, rows: np.ndarray, age: np.ndarray, positions: np.ndarray, pred: np.ndarray) -> None:
        """Park the MNN and constant-velocity predictions at each horizon until they mature."""
        slot = self._step % self._ring
        hist = self.phases + 1
        velocity = positions - self._pos_hist[rows, (age - 1) % hist]  # last difference, per step
        h = self._h_steps
        parked = np.empty((len(rows), len(h), 2, 2))
        parked[:, :, 0] = pred[:, h - 1]
        parked[:, :, 1] = positions[:, None, :] + h[None, :, None] * velocity[:, None, :]
        self._pending[rows, slot] = parked
        self._issued[rows, slot] = self._step

    def _score(self, rows: np.ndarray, positions: np.ndarray) -> None:
        """Compare every prediction whose horizon ends now with where its vehicle is."""
        issued_at = self._step - self._h_steps  # (J,)
        ring = issued_at % self._ring
        valid = self._issued[rows[:, None], ring[None, :]] == issued_at[None, :]  # (n, J)
        if not valid.any():
            return
        # Dense over (vehicle, horizon): a few hundred elements, cheaper than gathering the valid ones.
        err = self._pending[rows[:, None], ring[None, :], self._horizon_index[None, :]]  # (n, J, 2, 2)
        err -= positions[:, None, None, :]
        sq = np.einsum("njmc,njmc->njm", err, err)
        sq *= valid[:, :, None]
        self._sse += sq.sum(axis=0)
        self._count += valid.sum(axis=0)

    def accuracy(self) -> dict:
        """Running RMSE [m] per horizon since reset: MNN and constant velocity on the same predictions.

        {"horizons": [s, ...], "mnn": [m or None, ...], "cv": [...], "count": [n, ...]}; None where no
        prediction at that horizon has matured yet.
        """

        counts = self._count.tolist()

        def rmse(sse: np.ndarray) -> list:
            # math.sqrt: the same correctly rounded root as np.sqrt, without a NumPy call per value.
            return [math.sqrt(e / c) if c else None for e, c in zip(sse.tolist(), counts)]

        return {
            "horizons": list(self.horizons_s),
            "mnn": rmse(self._sse[:, 0]),
            "cv": rmse(self._sse[:, 1]),
            "count": counts,
        }

    def rmse(self) -> dict[float, float]:
        """Running MNN RMSE by horizon in seconds (NaN before any prediction matured)."""
        acc = self.accuracy()
        return {h: (float("nan") if v is None else v) for h, v in zip(acc["horizons"], acc["mnn"])}

    def accuracy_table(self) -> str:
        """The running accuracy as a printable table."""
        acc = self.accuracy()
        heads = [f"{h:g} s" for h in acc["horizons"]]
        width = max(8, *(len(h) + 2 for h in heads))

        def row(label: str, values: list, fmt: Callable[[Any], str]) -> str:
            return f"{label:<22}" + "".join(f"{fmt(v):>{width}}" for v in values)

        def metres(v: float | None) -> str:
            return "--" if v is None else f"{v:.3f}"

        lines = [
            row("live RMSE [m]", heads, str),
            row("MNN", acc["mnn"], metres),
            row("constant velocity", acc["cv"], metres),
            row("predictions scored", acc["count"], str),
        ]
        return "\n".join(lines)

    def info(self) -> dict:
        """What the env merges into each step's info: this step's predictions and the running accuracy."""
        out = {"predictions": self.current.as_dict()}
        if self.accuracy_enabled:
            out["prediction_accuracy"] = self.accuracy()
        return out

    # ---- introspection ---------------------------------------------------------------------------

    @property
    def tracked(self) -> int:
        """Number of vehicles tracked now."""
        return len(self._slots)

    @property
    def capacity(self) -> int:
        """Number of vehicle slots allocated (the most rogue vehicles seen at once, rounded up)."""
        return self._capacity

    def nbytes(self) -> int:
        """Bytes held by the per-vehicle arrays (bounded: independent of how long the run is)."""
        names = ("_state", "_pos_hist", "_age", "_slot_id", "_issued", "_pending")
        return int(sum(getattr(self, n).nbytes for n in names))

    def running_state(self, vehicle_id: int) -> np.ndarray:
        """A copy of one vehicle's running memory state rows (phases, state_size)."""
        slot = self._slots.get(int(vehicle_id))
        if slot is None:
            raise ConfigError(f"online predictor: vehicle_id {vehicle_id} is not tracked")
        return self._state[slot].copy()


def configured_predictor(env: Any) -> OnlinePredictor | None:
    """The predictor `env` should run after a reset: a hand-set one is kept; otherwise built from
    config["prediction"] (reused while those settings and the observation step are unchanged)."""
    current = getattr(env, "online_predictor", None)
    if current is not None and getattr(current, "settings", None) is None:
        return current
    settings = prediction_settings(env.config.get("prediction"))
    if settings is None:
        return None
    obs_dt = 1.0 / env.config["policy_frequency"]
    if current is not None and current.settings == settings and current.obs_dt == obs_dt:
        return current
    return OnlinePredictor.from_settings(settings, obs_dt)


# ---- the compiled passes of OnlinePredictor._advance_compiled -------------------------------------


@functools.cache
def _compiled_online() -> tuple[Callable, Callable]:
    """`_prepare_kernel` and `_look_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    jit = numba.njit(nogil=True, cache=True)
    return jit(_prepare_kernel), jit(_look_kernel)


def _prepare_kernel(
    pos_hist,
    rows,
    age,
    positions,
    context,
    k,
    s,
    n_history,
    u,
    flat,
    first,
    ready,
    r_idx,
    r_flat,
    r_last,
    r_pos,
):  # noqa: ANN001, ANN202
    """The position history, the fed vehicles' inputs and the ready vehicles' rows (`_advance`'s
    first lines and `_feed`'s gathers): the fed (age >= k) in road order get u (difference over k
    observations, / s, then the context), their state row slot * k + phase and whether it is
    their phase's first difference; the ready get their index, state row, last difference and
    position. Returns the counts of fed, ready and first differences."""
    hist = k + 1
    n_fed, n_ready, n_first = 0, 0, 0
    C = context.shape[1]
    for r in range(rows.shape[0]):
        row, a = rows[r], age[r]
        px, py = positions[r, 0], positions[r, 1]
        pos_hist[row, a % hist, 0] = px
        pos_hist[row, a % hist, 1] = py
        is_ready = a >= n_history - 1  # n_history positions seen, this one included
        ready[r] = is_ready
        if a < k:
            continue  # n_history > k: a vehicle not fed yet is not ready either
        prev = (a - k) % hist
        dx, dy = px - pos_hist[row, prev, 0], py - pos_hist[row, prev, 1]
        if s > 1:
            u[n_fed, 0], u[n_fed, 1] = dx / s, dy / s
        else:
            u[n_fed, 0], u[n_fed, 1] = dx, dy
        for c in range(C):
            u[n_fed, 2 + c] = context[r, c]
        flat[n_fed] = row * k + a % k
        first[n_fed] = a < 2 * k
        n_first += a < 2 * k
        n_fed += 1
        if is_ready:
            r_idx[n_ready] = r
            r_flat[n_ready] = row * k + a % k
            r_last[n_ready, 0], r_last[n_ready, 1] = dx / s, dy / s
            r_pos[n_ready, 0], r_pos[n_ready, 1] = px, py
            n_ready += 1
    return n_fed, n_ready, n_first


def _look_kernel(
    grid,
    r_idx,
    positions,
    g_lo,
    g_hi,
    g_keep,
    g_frac,
    interp,
    out,
    score,
    rows,
    age,
    pos_hist,
    step,
    h_steps,
    pending,
    issued,
    sse,
    count,
):  # noqa: ANN001, ANN202
    """`_advance`'s last part: the look-ahead on the observation grid (`_to_observation_grid`; not
    ready: the current position), then `_score` (sums over vehicles in road order, as NumPy's
    reduction adds them) and `_issue`."""
    n, N = out.shape[0], out.shape[1]
    for r in range(n):
        for t in range(N):
            out[r, t, 0], out[r, t, 1] = positions[r, 0], positions[r, 1]
    for q in range(r_idx.shape[0]):
        r = r_idx[q]
        for t in range(N):
            a, b = g_lo[t], g_hi[t]
            for c in range(2):
                if interp:
                    out[r, t, c] = grid[q, a, c] * g_keep[t] + grid[q, b, c] * g_frac[t]
                else:
                    out[r, t, c] = grid[q, a, c]
    if not score:
        return
    R, J = pending.shape[1], h_steps.shape[0]
    for j in range(J):
        issued_at = step - h_steps[j]
        slot = issued_at % R
        acc0, acc1, valid = 0.0, 0.0, 0
        for r in range(n):
            row = rows[r]
            if issued[row, slot] != issued_at:
                continue
            valid += 1
            ex = pending[row, slot, j, 0, 0] - positions[r, 0]
            ey = pending[row, slot, j, 0, 1] - positions[r, 1]
            acc0 += ex * ex + ey * ey
            ex = pending[row, slot, j, 1, 0] - positions[r, 0]
            ey = pending[row, slot, j, 1, 1] - positions[r, 1]
            acc1 += ex * ex + ey * ey
        sse[j, 0] += acc0
        sse[j, 1] += acc1
        count[j] += valid
    slot = step % R
    hist = pos_hist.shape[1]
    for q in range(r_idx.shape[0]):
        r = r_idx[q]
        row = rows[r]
        prev = (age[r] - 1) % hist
        px, py = positions[r, 0], positions[r, 1]
        vx, vy = px - pos_hist[row, prev, 0], py - pos_hist[row, prev, 1]  # last difference, per step
        for j in range(J):
            h = h_steps[j]
            pending[row, slot, j, 0, 0], pending[row, slot, j, 0, 1] = out[r, h - 1, 0], out[r, h - 1, 1]
            pending[row, slot, j, 1, 0], pending[row, slot, j, 1, 1] = px + h * vx, py + h * vy
        issued[row, slot] = step
