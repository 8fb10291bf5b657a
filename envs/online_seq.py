"""Online sequence-MNN look-ahead for every rogue vehicle: the distribution, stepped with the env.

`SeqOnlinePredictor` is what the env runs when `config["prediction"]["weights"]` names sequence MNN
weights (format 3, predictor.seqmnn). Each step it reads every vehicle on the road from the
traffic tables as one feature frame (envs.road_kinematics.traffic_frame: one compiled pass plus a
few column reads, no loop over vehicles) and hands it, with the rows of the rogue vehicles, to
predictor.seqonline.SeqLookahead: the same object an offline user steps with the same frames, so
the live look-ahead equals the offline one (tests/test_online_seq.py).

It reports what OnlinePredictor reports (`current`, `info()`, live accuracy against constant
velocity, envs.online_accuracy) with `positions` = the mixture mean, plus `modes`, `mode_probs` and
`sigma`. Rates: the weights must step at the env's observation step (1 / policy_frequency) and
predict at least `prediction.horizon` ahead, with `prediction.history` = the weights' history;
anything else is refused with one ConfigError line. The road geometry the features read
(lateral offsets) is always the env's (highway-env lanes), whatever road the weights were trained on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from roguesim.envs.errors import ConfigError
from roguesim.envs.online_accuracy import AccuracyReports, park, score
from roguesim.envs.prediction_settings import RATE_TOL, whole_steps
from roguesim.envs.predictions import Predictions
from roguesim.envs.road_kinematics import traffic_frame
from roguesim.predictor.features import HIGHWAY_ROAD
from roguesim.predictor.seqmnn import SeqMNN
from roguesim.predictor.seqonline import SeqLookahead
from roguesim.predictor.slot_kernel import assign_slots

__all__ = ["SeqOnlinePredictor"]

HORIZONS_S = (1.0, 2.0, 3.0, 4.0, 5.0)
_NEVER = np.iinfo(np.int64).min  # "no prediction parked here"


class SeqOnlinePredictor(AccuracyReports):
    """The sequence MNN's look-ahead distribution of every rogue vehicle, one `update` per env step."""

    # Per-slot arrays (grown by _allocate): vehicle id, last observed position, and the ring of
    # parked predictions with the step each was issued at.
    _slot_id: np.ndarray
    _seen: np.ndarray
    _last: np.ndarray
    _issued: np.ndarray
    _pending: np.ndarray

    def __init__(
        self,
        model: SeqMNN,
        obs_dt: float,
        *,
        horizon: float = 5.0,
        history: float = 3.0,
        accuracy: bool = True,
        settings: Mapping | None = None,
        name: str = "sequence MNN weights",
    ) -> None:
        if abs(model.dt - obs_dt) > RATE_TOL * obs_dt:
            raise ConfigError(
                f"config key 'prediction.weights' = {name!r}: the sequence MNN steps every {model.dt:g} s, "
                f"the env observes every {obs_dt:g} s (1 / policy_frequency); set policy_frequency to "
                f"{1.0 / model.dt:g} or use weights trained at {obs_dt:g} s"
            )
        self.obs_dt = float(obs_dt)
        self.horizon = float(horizon)
        self.history = float(history)
        self.n_out = whole_steps(self.horizon, self.obs_dt, "prediction.horizon")
        if self.n_out > model.knots[-1]:
            raise ConfigError(
                f"config key 'prediction.horizon' = {self.horizon:g}: the sequence MNN weights {name!r} "
                f"predict only {model.knots[-1] * model.dt:g} s ahead"
            )
        if abs(self.history - model.features.history_s) > 1e-9:
            raise ConfigError(
                f"config key 'prediction.history' = {self.history:g}: the sequence MNN weights {name!r} "
                f"read {model.features.history_s:g} s of history"
            )
        if model.features.road != HIGHWAY_ROAD:
            # Lateral offsets are from the centre of the env's own lanes.
            model = dataclasses.replace(
                model, features=dataclasses.replace(model.features, road=HIGHWAY_ROAD)
            )
        self.model = model
        self.accuracy_enabled = bool(accuracy)
        self.settings = dict(settings) if settings is not None else None
        self.offsets = np.arange(1, self.n_out + 1) * self.obs_dt
        self.offsets.setflags(write=False)
        self.horizons_s = tuple(h for h in HORIZONS_S if h <= self.horizon + 1e-9) or (self.horizon,)
        self._h_steps = np.array([whole_steps(h, self.obs_dt, "prediction.horizon") for h in self.horizons_s])
        self._ring = int(self._h_steps.max()) + 1
        self._capacity = 0
        self._allocate(8)
        self.reset()

    def _allocate(self, capacity: int) -> None:
        """Per-slot arrays for `capacity` vehicles (existing rows kept)."""
        old, J, R = self._capacity, len(self.horizons_s), self._ring
        specs = {
            "_slot_id": ((), -1, np.int64),
            "_seen": ((), _NEVER, np.int64),  # the step each slot's vehicle was last seen
            "_last": ((2,), 0.0, np.float64),
            "_issued": ((R,), _NEVER, np.int64),
            "_pending": ((R, J, 2, 2), 0.0, np.float64),  # (ring, horizon, [MNN, CV], xy)
        }
        for name, (shape, fill, dtype) in specs.items():
            arr = np.full((capacity, *shape), fill, dtype=dtype)
            if old:
                arr[:old] = getattr(self, name)
            setattr(self, name, arr)
        self._capacity = capacity

    def reset(self, env: Any = None) -> None:
        """Forget every vehicle and the running accuracy; with `env`, observe its first frame."""
        self.look = SeqLookahead(self.model, self.horizon)
        self._slot_id[:] = -1
        self._issued[:] = _NEVER
        self._step = -1
        J, K, N = len(self.horizons_s), self.model.modes, self.n_out
        self._sse = np.zeros((J, 2))
        self._count = np.zeros(J, dtype=np.int64)
        self.current = Predictions(
            0.0,
            np.zeros(0, np.int64),
            np.zeros(0, bool),
            np.zeros((0, 2)),
            np.zeros((0, N, 2)),
            self.offsets,
            np.zeros((0, K, N, 2)),
            np.zeros((0, K)),
            np.zeros((0, K, N, 2)),
        )
        if env is not None:
            self.update(env)

    def update(self, env: Any) -> Predictions:
        """Observe every vehicle of `env` (wrapped or not) and refresh the rogues' look-ahead."""
        base = env.unwrapped
        frame, rogue = traffic_frame(base)
        out = self.look.step(frame, rogue)
        ids, ready = out["ids"], out["ready"]
        observed = np.stack([frame.x[rogue], frame.y[rogue]], axis=1)
        rows = self._assign_slots(ids)
        self._step += 1
        if self.accuracy_enabled:
            score(
                self._pending, self._issued, self._step, self._ring, self._h_steps, rows, observed,
                self._sse, self._count,
            )  # fmt: skip
            if ready.any():
                # Ready vehicles were seen last step: _last is their previous position.
                r = rows[ready]
                slot = self._step % self._ring
                park(
                    self._pending, self._issued, self._step, slot, self._h_steps, r, observed[ready],
                    self._last[r], out["positions"][ready],
                )  # fmt: skip
        self._last[rows] = observed
        self.current = Predictions(
            float(base.time),
            ids,
            ready,
            observed,
            out["positions"],
            self.offsets,
            out["modes"],
            out["mode_probs"],
            out["sigma"],
        )
        return self.current

    def _assign_slots(self, ids: np.ndarray) -> np.ndarray:
        """Slot of each id (one compiled pass): ids gone from the road free theirs, new ids take free ones."""
        rows, new = assign_slots(
            lambda: (self._slot_id, self._seen),
            lambda k: self._allocate(max(2 * self._capacity, self._capacity + k)),
            self._step + 1,
            0,
            ids,
        )
        self._issued[rows[new]] = _NEVER  # a reused slot's parked predictions were another vehicle's
        return rows

    @property
    def tracked(self) -> int:
        """Number of vehicles tracked now."""
        return int(np.count_nonzero(self._slot_id >= 0))

    @property
    def capacity(self) -> int:
        """Number of vehicle slots allocated."""
        return self._capacity
