"""A gymnasium observation wrapper that adds the MNN look-ahead of the nearest rogue vehicles."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from roguesim.envs.errors import ConfigError

PREDICTIONS_ENV_ID = "rogue-highway-predictions-v0"


def to_ego_frame(points: np.ndarray, ego_position: np.ndarray, ego_heading: float) -> np.ndarray:
    """World points (..., 2) -> the ego frame: origin at the ego, x along its heading, y to its side.

    The rotation is by -heading, so y keeps highway-env's handedness (its y axis points to the
    right-hand lanes, i.e. positive y is to the ego's right when it drives along +x).
    """
    c, s = np.cos(ego_heading), np.sin(ego_heading)
    d = np.asarray(points, dtype=np.float64) - np.asarray(ego_position, dtype=np.float64)
    out = np.empty_like(d)
    out[..., 0] = c * d[..., 0] + s * d[..., 1]
    out[..., 1] = -s * d[..., 0] + c * d[..., 1]
    return out


class RoguePredictionObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Adds the predicted trajectories of the K nearest rogue vehicles, in the ego frame, to the observation.

    The observation becomes a `spaces.Dict`:

    - ``"observation"``: the wrapped env's observation, unchanged (same space);
    - ``"predictions"``: ``Box(-max_distance, max_distance, (K, T, 2), float32)``: the look-ahead of
      the K nearest rogue vehicles with a ready prediction (nearest first, by current distance),
      at ``interval, 2 * interval, ..., T * interval`` seconds ahead, relative to the ego's current
      pose (metres; x along the ego heading, y to its right as in highway-env), clipped to the bounds;
    - ``"mask"``: ``MultiBinary(K)``: 1 where the slot holds a ready prediction; empty slots are 0
      and their trajectories zeros;
    - with ``conflicts=True``, ``"conflicts"``: ``Box(0, 1, (K,), float32)``: for each slot, how soon
      the env's conflict warnings (``info["conflicts"]``) predict that rogue to conflict with the ego,
      as ``1 - time_to_conflict / horizon`` (1: now, 0: no predicted conflict within the horizon).

    With ``flatten=True`` the Dict is flattened into one float32 ``Box`` (gymnasium's
    `spaces.flatten`; the wrapped observation first, then predictions, then the mask).

    The wrapped env must run online prediction (``config["prediction"]`` enabled), and
    ``T * interval`` must not exceed its horizon; ``interval`` must be a whole number of env steps.

    Example:
        >>> import gymnasium as gym
        >>> from roguesim import envs
        >>> env = gym.make("rogue-highway-v0", config={"prediction": {"weights": "ngsim"},
        ...                "normal_vehicles_count": 10, "rogue_vehicles_count": 4})
        >>> env = envs.RoguePredictionObservation(env, num_vehicles=3, num_points=10, interval=0.5)
        >>> obs, info = env.reset(seed=0)
        >>> obs["predictions"].shape, obs["mask"].tolist()
        ((3, 10, 2), [0, 0, 0])
        >>> for _ in range(61):  # 3 s of history at 20 Hz makes the rogue vehicles ready
        ...     obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> obs["mask"].tolist(), env.observation_space.contains(obs)
        ([1, 1, 1], True)
    """

    def __init__(
        self,
        env: gym.Env,
        num_vehicles: int = 5,
        num_points: int = 10,
        interval: float = 0.5,
        max_distance: float = 500.0,
        flatten: bool = False,
        conflicts: bool = False,
    ) -> None:
        """K = num_vehicles slots, T = num_points points every `interval` s, clipped to +-max_distance m."""
        gym.utils.RecordConstructorArgs.__init__(
            self,
            num_vehicles=num_vehicles,
            num_points=num_points,
            interval=interval,
            max_distance=max_distance,
            flatten=flatten,
            conflicts=conflicts,
        )
        gym.ObservationWrapper.__init__(self, env)
        for name, value in (("num_vehicles", num_vehicles), ("num_points", num_points)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"wrapper argument {name} = {value!r}: expected an integer >= 1")
        for name, number in (("interval", interval), ("max_distance", max_distance)):
            if (
                isinstance(number, bool)
                or not isinstance(number, (int, float))
                or not number > 0
                or not np.isfinite(number)
            ):
                raise ConfigError(f"wrapper argument {name} = {number!r}: expected a positive number")
        for name, value in (("flatten", flatten), ("conflicts", conflicts)):
            if not isinstance(value, bool):
                raise ConfigError(f"wrapper argument {name} = {value!r}: expected true or false")
        scenario: Any = env.unwrapped  # a RogueHighwayEnv (gymnasium types it as a plain Env)
        if conflicts and scenario.config.get("conflict_margin") is None:
            raise ConfigError(
                "wrapper argument conflicts = True: the env raises no conflict warnings "
                "(config key 'conflict_margin' is None)"
            )
        self.conflicts = conflicts
        self.num_vehicles = int(num_vehicles)
        self.num_points = int(num_points)
        self.interval = float(interval)
        self.max_distance = float(max_distance)
        self.flatten = flatten
        # An OrderedDict keeps this key order (a plain dict would be sorted), also when flattened.
        self.dict_space = spaces.Dict(
            OrderedDict(
                [
                    ("observation", env.observation_space),
                    (
                        "predictions",
                        spaces.Box(
                            -self.max_distance,
                            self.max_distance,
                            (self.num_vehicles, self.num_points, 2),
                            np.float32,
                        ),
                    ),
                    ("mask", spaces.MultiBinary(self.num_vehicles)),
                ]
                + (
                    [("conflicts", spaces.Box(0.0, 1.0, (self.num_vehicles,), np.float32))]
                    if conflicts
                    else []
                )
            )
        )
        self.observation_space = spaces.flatten_space(self.dict_space) if flatten else self.dict_space
        self._index = self._sample_index()

    def _predictor(self) -> Any:
        predictor = getattr(self.env.unwrapped, "online_predictor", None)
        if predictor is None:
            raise ConfigError(
                "wrapper RoguePredictionObservation: the env runs no online prediction; "
                "enable config key 'prediction' (e.g. {'prediction': {'weights': 'ngsim'}})"
            )
        return predictor

    def _sample_index(self) -> np.ndarray:
        """Indices into the predictor's look-ahead grid of the T sub-sampled points."""
        predictor = self._predictor()
        dt = float(predictor.obs_dt)
        per = round(self.interval / dt)
        if per < 1 or abs(per * dt - self.interval) > 1e-6 * self.interval:
            raise ConfigError(
                f"wrapper argument interval = {self.interval:g}: not a whole number of {dt:g} s env steps"
            )
        index = per * np.arange(1, self.num_points + 1) - 1
        if index[-1] >= predictor.n_out:
            raise ConfigError(
                f"wrapper arguments num_points x interval = {self.num_points * self.interval:g} s: "
                f"longer than the prediction horizon {predictor.horizon:g} s"
            )
        return index

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset the env (a config change through options is re-validated) and observe."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._index = self._sample_index()
        return self.observation(obs), info

    def observation(self, observation: Any) -> Any:
        """The wrapped observation plus the K nearest rogue look-aheads in the ego frame, and their mask."""
        base: Any = self.env.unwrapped
        current = self._predictor().current
        K, T = self.num_vehicles, self.num_points
        trajectories = np.zeros((K, T, 2), dtype=np.float32)
        mask = np.zeros(K, dtype=np.int8)
        urgency = np.zeros(K, dtype=np.float32)
        ready = np.flatnonzero(current.ready)
        if ready.size:
            ego = base.vehicle
            gap = current.observed[ready] - ego.position
            nearest = ready[np.argsort(np.hypot(gap[:, 0], gap[:, 1]), kind="stable")[:K]]
            rel = to_ego_frame(current.positions[nearest][:, self._index], ego.position, float(ego.heading))
            m = len(nearest)
            trajectories[:m] = np.clip(rel, -self.max_distance, self.max_distance)
            mask[:m] = 1
            if self.conflicts:
                urgency[:m] = self._ego_urgency(current.ids[nearest], float(current.offsets[-1]))
        out = {"observation": observation, "predictions": trajectories, "mask": mask}
        if self.conflicts:
            out["conflicts"] = urgency
        return spaces.flatten(self.dict_space, out) if self.flatten else out

    def _ego_urgency(self, ids: np.ndarray, horizon: float) -> np.ndarray:
        """Per id: 1 - (time to its predicted conflict with the ego) / horizon, 0 without one."""
        base: Any = self.env.unwrapped
        warnings = base.conflicts
        with_ego = np.asarray(warnings["other_ids"]) == base.vehicle.vehicle_id
        soonest: dict[int, float] = {}
        for rogue, ttc in zip(
            warnings["rogue_ids"][with_ego].tolist(), warnings["time_to_conflict"][with_ego].tolist()
        ):
            soonest[rogue] = min(ttc, soonest.get(rogue, ttc))
        return np.array(
            [1.0 - soonest[v] / horizon if v in soonest else 0.0 for v in ids.tolist()], np.float32
        )


def make_predictions_env(
    config: dict | None = None, render_mode: str | None = None, **wrapper_kwargs: Any
) -> RoguePredictionObservation:
    """rogue-highway-v0 wrapped in RoguePredictionObservation (entry point of PREDICTIONS_ENV_ID)."""
    from roguesim.envs.rogue_highway import RogueHighwayEnv

    return RoguePredictionObservation(
        RogueHighwayEnv(config=config, render_mode=render_mode), **wrapper_kwargs
    )
