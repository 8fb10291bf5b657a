"""Online MNN look-ahead for every rogue vehicle, stepped with the simulation, with live accuracy.

One `OnlinePredictor` owns the memory state of every tracked rogue vehicle as batched arrays (one
row of the predictor's `(n_vehicles, ...)` state per vehicle and phase, see below). At every
observation it feeds each vehicle's newly observed position difference into its running state
with one `mnn_step` call for all vehicles, rolls a copy of the state forward over the horizon
(the running state is never touched by the roll-out) and turns the predicted differences into
world-frame positions: last observed position + cumulative sum.

Rates (envs.prediction_settings.rate_plan): the look-ahead is always reported on the observation
grid (`obs_dt`, `obs_dt * 2`, ..., horizon), whatever the weights' own step.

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

Live accuracy (envs.online_accuracy): every look-ahead is scored against where its vehicle really
is once its horizon has passed, beside a constant-velocity prediction on the same vehicle.

Memory is bounded: per-slot ring buffers of fixed length (no list grows with time); the number of
slots grows only with the largest number of rogue vehicles on the road at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from roguesim.envs.errors import ConfigError
from roguesim.envs.online_accuracy import AccuracyReports, park, score
from roguesim.envs.online_kernels import compiled_online
from roguesim.envs.prediction_settings import (
    rate_plan,
    whole_steps,
)
from roguesim.envs.predictions import Predictions
from roguesim.envs.road_kinematics import kinematics_rows
from roguesim.predictor import MNNParams, MNNState, mnn_prime, mnn_step
from roguesim.predictor.context import frame_context
from roguesim.predictor.kernels import BACKENDS, horizon_positions, mnn_step_rows, rollout_positions
from roguesim.predictor.mnn import horizon_offsets

__all__ = ["OnlinePredictor"]

HORIZONS_S = (1.0, 2.0, 3.0, 4.0, 5.0)
# "No prediction parked here": far below any step number minus a horizon.
_NEVER = np.iinfo(np.int64).min


# ---- the online predictor ----------------------------------------------------------------------


class OnlinePredictor(AccuracyReports):
    """Batched MNN memory states of every tracked rogue vehicle, stepped once per observation."""

    # Per-slot arrays (grown by _allocate): memory state per phase, positions, observations seen,
    # vehicle id, and the ring of parked predictions with the step each was issued at.
    _state: np.ndarray
    _pos_hist: np.ndarray
    _age: np.ndarray
    _slot_id: np.ndarray
    _issued: np.ndarray
    _pending: np.ndarray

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
        self.phases, self.substeps = rate_plan(params.dt, self.obs_dt)
        self.n_out = whole_steps(self.horizon, self.obs_dt, "prediction.horizon")
        self.n_history = whole_steps(self.history, self.obs_dt, "prediction.history")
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
        self._h_steps = np.array([whole_steps(h, self.obs_dt, "prediction.horizon") for h in self.horizons_s])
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
        rows, idx = kinematics_rows(base)  # every vehicle on the road, read from the tables
        if self._context_inputs:
            # The traffic context of every rogue, from the kinematics of every vehicle on the road.
            ids, pos, vx, lane = (
                rows[:, 4].astype(np.int64),
                rows[:, :2],
                rows[:, 2],
                rows[:, 3].astype(np.int64),
            )
            context = frame_context(pos[:, 0], lane, vx, idx, self._context_inputs, backend=self.backend)
            return self.observe(ids[idx], pos[idx], float(base.time), context)
        return self.observe(rows[idx, 4].astype(np.int64), rows[idx, :2], float(base.time))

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
        prepare, look = compiled_online()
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
        previous = self._pos_hist[rows, (age - 1) % (self.phases + 1)]
        slot = self._step % self._ring
        park(self._pending, self._issued, self._step, slot, self._h_steps, rows, positions, previous, pred)

    def _score(self, rows: np.ndarray, positions: np.ndarray) -> None:
        """Compare every prediction whose horizon ends now with where its vehicle is."""
        score(
            self._pending,
            self._issued,
            self._step,
            self._ring,
            self._h_steps,
            rows,
            positions,
            self._sse,
            self._count,
        )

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
