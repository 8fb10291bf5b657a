"""highway-env's RoadNetwork and StraightLane for the scenario's straight road, the same answers faster.

- `FastStraightLane`: for a lane along +x, local coordinates are two subtractions. highway-env's
  `np.dot(delta, (1, 0))` is `delta0 * 1 + delta1 * 0` (fused or not, exact), so the values are equal.
- `FastRoadNetwork.get_closest_lane_index`: parallel lanes share the longitudinal and heading terms of
  `distance_with_heading`; only the lateral term is computed per lane, in the same order of additions.
The highway-env vehicles on the road (the ego, user-added vehicles) query these lanes every tick.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork
from highway_env.utils import wrap_to_pi

# Geometric slack for "provably apart" decisions; rounding differences are ~1e-10 m at 10 km.
_MARGIN = 1e-6


class FastStraightLane(StraightLane):
    """A StraightLane whose scalar queries avoid temporary arrays when it runs along +x."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.aligned = bool(
            self.direction[0] == 1.0
            and self.direction[1] == 0.0
            and self.direction_lateral[0] == 0.0
            and self.direction_lateral[1] == 1.0
        )
        self.sx, self.sy = float(self.start[0]), float(self.start[1])

    @classmethod
    def from_lane(cls, lane: StraightLane) -> FastStraightLane:
        """The same lane geometry and attributes as `lane`."""
        return cls(
            lane.start, lane.end, lane.width, lane.line_types, lane.forbidden, lane.speed_limit, lane.priority
        )

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        if self.aligned:
            return float(position[0] - self.sx), float(position[1] - self.sy)
        return super().local_coordinates(position)

    def on_lane(
        self,
        position: np.ndarray,
        longitudinal: float | None = None,
        lateral: float | None = None,
        margin: float = 0,
    ) -> bool:
        if longitudinal is None or lateral is None:
            longitudinal, lateral = self.local_coordinates(position)
        return (
            abs(lateral) <= self.width / 2 + margin
            and -self.VEHICLE_LENGTH <= longitudinal < self.length + self.VEHICLE_LENGTH
        )

    def is_reachable_from(self, position: np.ndarray) -> bool:
        if self.forbidden:
            return False
        longitudinal, lateral = self.local_coordinates(position)
        return abs(lateral) <= 2 * self.width and 0 <= longitudinal < self.length + self.VEHICLE_LENGTH

    def distance_with_heading(self, position: np.ndarray, heading: float | None, heading_weight: float = 1.0):
        if heading is None:
            return self.distance(position)
        s, r = self.local_coordinates(position)
        angle = abs(wrap_to_pi(heading - self.heading))
        return abs(r) + max(s - self.length, 0) + max(0 - s, 0) + heading_weight * angle


class FastRoadNetwork(RoadNetwork):
    """A RoadNetwork with cached lane lookup and a shortcut closest-lane search for parallel lanes."""

    def __init__(self) -> None:
        super().__init__()
        self._lanes: dict = {}
        self._parallel: tuple = ()

    def add_lane(self, _from: str, _to: str, lane) -> None:
        super().add_lane(_from, _to, lane)
        self._refresh()

    def _refresh(self) -> None:
        self._lanes = self.lanes_dict()
        lanes = list(self._lanes.values())
        first = lanes[0] if lanes else None
        if first is not None and all(
            isinstance(lane, FastStraightLane)
            and lane.aligned
            and lane.sx == first.sx
            and lane.length == first.length
            and lane.heading == first.heading
            for lane in lanes
        ):
            self._parallel = (first, [(index, lane.sy) for index, lane in self._lanes.items()])
        else:
            self._parallel = ()

    def lanes(self) -> dict:
        """Lane index -> lane, in graph order (kept current by add_lane; call _refresh after editing
        `graph` directly)."""
        return self._lanes

    def get_lane(self, index: LaneIndex):
        try:
            return self._lanes[index]
        except (KeyError, TypeError):  # e.g. a None lane id: RoadNetwork resolves or raises
            return super().get_lane(index)

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        if not self._parallel:
            return super().get_closest_lane_index(position, heading)
        # RoadNetwork.get_closest_lane_index: argmin (first minimum) of distance_with_heading, lane order.
        lane, rows = self._parallel
        s = float(position[0] - lane.sx)
        t1, t2 = max(s - lane.length, 0), max(0 - s, 0)
        angle = None if heading is None else 1.0 * abs(wrap_to_pi(heading - lane.heading))
        py = position[1]
        best, best_d = None, None
        for index, sy in rows:
            d = abs(float(py - sy)) + t1 + t2
            if angle is not None:
                d = d + angle
            if best_d is None or d < best_d:
                best, best_d = index, d
        return best


def fast_straight_road_network(lanes: int, length: float, speed_limit: float) -> FastRoadNetwork:
    """RoadNetwork.straight_road_network with FastStraightLane lanes (identical geometry)."""
    stock = RoadNetwork.straight_road_network(lanes, length=length, speed_limit=speed_limit)
    net = FastRoadNetwork()
    for _from, tos in stock.graph.items():
        for _to, lane_list in tos.items():
            for lane in lane_list:
                net.add_lane(_from, _to, FastStraightLane.from_lane(lane))
    return net
