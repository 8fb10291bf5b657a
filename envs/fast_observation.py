"""highway-env's Kinematics observation computed on arrays, without pandas (same float32 values)."""

from __future__ import annotations

import numpy as np
from highway_env.envs.common.observation import KinematicObservation
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.lanes import FastStraightLane
from roguesim.envs.traffic_arrays import F, gather

# Features this path computes; any other feature falls back to the stock (pandas) path.
_FEATURES = {"presence", "x", "y", "vx", "vy", "heading", "cos_h", "sin_h"}
_RELATIVE = ("x", "y", "vx", "vy")


class FastKinematicObservation(KinematicObservation):
    """KinematicObservation.observe on NumPy arrays; falls back to it for what it does not cover."""

    def _covered(self) -> bool:
        observer = self.observer_vehicle
        return (
            set(self.features) <= _FEATURES
            and self.vehicles_count >= 2
            and isinstance(observer.lane, FastStraightLane)
            and observer.lane.aligned
            and not self.env.road.objects  # RoadObject.to_dict has no "heading": leave obstacles to pandas
        )

    def observe(self) -> np.ndarray:
        if not self.env.road:
            return np.zeros(self.space().shape)
        if not self._covered():
            return super().observe()
        observer = self.observer_vehicle
        road = self.env.road
        if road.objects_vehicles and observer is road.objects_vehicles[0]:
            # The ego observes: the state of every row at once, no vehicle objects.
            rows = road.traffic.alive_rows()
            state = gather(road.traffic.f, rows, (F.X, F.Y, F.HEADING, F.SPEED))
            positions = state[:, :2]
            me: int | None = 0  # row 0, the observer, comes first
        else:
            vehicles = road.vehicles
            state = None
            positions = np.array([v.position for v in vehicles], dtype=np.float64).reshape(len(vehicles), 2)
            me = next((k for k, v in enumerate(vehicles) if v is observer), None)
        # Road.close_objects_to: within PERCEPTION_DISTANCE, ahead unless see_behind,
        # sorted by |lane distance|.
        if me is None:
            origin = np.asarray(observer.position, dtype=np.float64)
            others = np.arange(len(positions))
        else:
            origin = positions[me]
            others = np.delete(np.arange(len(positions)), me)
        delta = positions[others] - origin
        dist = np.sqrt(np.vecdot(delta, delta))  # == np.linalg.norm row by row (fused dot)
        lane = observer.lane
        lane_dist = (positions[others, 0] - lane.sx) - (origin[0] - lane.sx)
        keep = dist < self.env.PERCEPTION_DISTANCE
        if not self.see_behind:
            keep &= -2 * observer.LENGTH < lane_dist
        idx = np.flatnonzero(keep)
        if self.order == "sorted":
            idx = idx[np.argsort(np.abs(lane_dist[idx]), kind="stable")]
        chosen = others[idx[: self.vehicles_count - 1]]
        if state is None:
            table = self._table([observer] + [vehicles[k] for k in chosen])
        else:
            table = self._state_table(state[np.concatenate(([0], chosen))])  # the observer is row 0
        if len(chosen) and not self.absolute:
            table[1:, :4] -= table[0, :4]
        columns = {
            "x": table[:, 0],
            "y": table[:, 1],
            "vx": table[:, 2],
            "vy": table[:, 3],
            "heading": table[:, 4],
            "cos_h": table[:, 5],
            "sin_h": table[:, 6],
        }
        if self.normalize:
            self._normalize(columns)
        obs = np.zeros((self.vehicles_count, len(self.features)), dtype=np.float64)
        for k, feature in enumerate(self.features):
            obs[: table.shape[0], k] = 1.0 if feature == "presence" else columns[feature]
        if self.order == "shuffled":
            self.env.np_random.shuffle(obs[1:])
        return obs.astype(np.float32)  # KinematicObservation.space() dtype (building the Box costs ~40 us)

    @classmethod
    def _table(cls, objects: list) -> np.ndarray:
        """Rows of x, y, vx, vy, heading, cos_h, sin_h as Vehicle.to_dict gives them."""
        state = np.array(
            [(o.position[0], o.position[1], o.heading, o.speed) for o in objects], dtype=np.float64
        ).reshape(len(objects), 4)
        return cls._state_table(state)

    @staticmethod
    def _state_table(state: np.ndarray) -> np.ndarray:
        """_table from rows of x, y, heading, speed."""
        cos_h, sin_h = np.cos(state[:, 2]), np.sin(state[:, 2])
        speed = state[:, 3]
        return np.stack(
            [state[:, 0], state[:, 1], speed * cos_h, speed * sin_h, state[:, 2], cos_h, sin_h], axis=1
        )

    def _normalize(self, columns: dict) -> None:
        """KinematicObservation.normalize_obs on arrays (lmap, then clip to [-1, 1])."""
        # features_range is set by KinematicObservation.__init__ (untyped there).
        if not self.features_range:  # type: ignore[has-type]
            side_lanes = self.env.road.network.all_side_lanes(self.observer_vehicle.lane_index)
            self.features_range = {
                "x": [-5.0 * Vehicle.MAX_SPEED, 5.0 * Vehicle.MAX_SPEED],
                "y": [
                    -AbstractLane.DEFAULT_WIDTH * len(side_lanes),
                    AbstractLane.DEFAULT_WIDTH * len(side_lanes),
                ],
                "vx": [-2 * Vehicle.MAX_SPEED, 2 * Vehicle.MAX_SPEED],
                "vy": [-2 * Vehicle.MAX_SPEED, 2 * Vehicle.MAX_SPEED],
            }
        for feature, f_range in self.features_range.items():
            if feature in self.features and feature in columns:
                value = -1 + (columns[feature] - f_range[0]) * (1 - -1) / (f_range[1] - f_range[0])
                columns[feature] = np.clip(value, -1, 1) if self.clip else value
