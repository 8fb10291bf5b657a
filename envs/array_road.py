"""The array engine behind highway-env's Road: traffic in `TrafficArrays`, stepped by compiled kernels.

`ArrayRoad` is a highway-env `Road` whose traffic lives in arrays; the ego stays a highway-env
vehicle (any action type), mirrored into row 0 every tick so the traffic sees it. What highway-env
asks of a road (`vehicles`, `neighbour_vehicles`, `close_objects_to`) is answered with
`VehicleView`s: read-only snapshots of a row, made only when asked and valid for the current tick.
Everything that reads the whole traffic (observation, prediction, logging) reads `arrays()` instead.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import cutin_wait, is_heavy
from roguesim.envs.traffic_arrays import (
    CLASSES,
    KIND_CODE,
    N_EVENT,
    E,
    F,
    I,
    RoadGeometry,
    TrafficArrays,
    gather,
)
from roguesim.envs.traffic_kernels import (
    collide,
    decide,
    lane_members,
    lateral_reference,
    move,
    neighbours_at,
)
from roguesim.envs.vehicle_view import SEGMENT, VehicleGone, VehicleView


class _RoadVehicles(list):
    """The list `ArrayRoad.vehicles` returns: appending a highway-env vehicle puts it on the road
    beside the traffic (ArrayRoad.add_object), as `road.vehicles.append(v)` does on a stock Road."""

    def __init__(self, road: ArrayRoad, items: list) -> None:
        super().__init__(items)
        self._road = road

    def append(self, vehicle: Vehicle) -> None:
        self._road.add_object(vehicle)
        super().append(vehicle)

    def extend(self, vehicles: Any) -> None:
        for v in vehicles:
            self.append(v)

    def remove(self, vehicle: Vehicle) -> None:
        self._road.remove_object(vehicle)
        super().remove(vehicle)


class ArrayRoad(Road):
    """A straight multi-lane Road whose traffic is stepped on arrays.

    `objects_vehicles` are the highway-env vehicles on it: the ego first (row 0), then any a user
    adds (`add_object`, or `road.vehicles.append`). Each has a row of its own that mirrors it every
    tick (I.EXTERNAL: the kernels do not drive it), so the traffic follows it, yields to it and
    collides with it; collision pushes and crash flags are handed back to the object.
    """

    def __init__(self, *args: Any, geometry: RoadGeometry, rogue_color: tuple, **kwargs: Any) -> None:
        self.traffic: TrafficArrays = TrafficArrays()
        self.geometry = geometry
        self.rogue_color: tuple = rogue_color
        self.rngs: dict[int, np.random.Generator] = {}  # row -> the cut-in rogue's own stream
        self.objects_vehicles: list[Vehicle] = []
        self.object_rows: dict[int, int] = {}  # id(object) -> its row
        self.ego_external = True  # False: the ego is an autopilot row, its object only mirrors it
        self.rogue_events: list[dict] = []
        # Ids for user-added vehicles without one (the env sets it to its own id counter).
        self.new_vehicle_id: Callable[[], int] = itertools.count(10**9).__next__
        self._events = np.zeros((16, N_EVENT))
        self._views: list[Vehicle] | None = None
        self._view_cache: dict[int, VehicleView] = {}
        self._members: tuple | None = None
        super().__init__(*args, **kwargs)

    # ----- highway-env's Road interface ----------------------------------------------------------------

    @property
    def vehicles(self) -> list[Vehicle]:
        """The highway-env vehicles (the ego first), then a view of every other traffic row."""
        if self._views is None:
            rows = self.traffic.alive_rows()
            own = self.object_rows.values()
            views = [self.view(int(r)) for r in rows if r != 0 and r not in own]
            self._views = list(self.objects_vehicles) + views
        return _RoadVehicles(self, self._views)

    @vehicles.setter
    def vehicles(self, vehicles: list[Vehicle]) -> None:
        """The highway-env vehicles of the road: the first is the ego (row 0), each other one gets a
        row of its own (views in the list are skipped: their rows are the traffic)."""
        objects = [v for v in vehicles if not isinstance(v, VehicleView)]
        for v in list(self.objects_vehicles[1:]):
            if all(v is not o for o in objects):
                self.remove_object(v)
        if objects:
            if self.objects_vehicles:
                self.object_rows.pop(id(self.objects_vehicles[0]), None)
            self.objects_vehicles[:1] = objects[:1]
            self.object_rows[id(objects[0])] = 0
            for v in objects[1:]:
                if id(v) not in self.object_rows:
                    self.add_object(v)
        self._views = None

    def add_object(self, vehicle: Vehicle) -> int:
        """Put a highway-env vehicle on the road beside the traffic (the first one is the ego, row 0);
        returns its row. It acts and steps as highway-env drives it; the traffic sees it."""
        if id(vehicle) in self.object_rows:
            return self.object_rows[id(vehicle)]
        if not self.objects_vehicles:
            self.objects_vehicles.append(vehicle)
            self.object_rows[id(vehicle)] = 0
            return 0
        t = self.traffic
        row = t.free_row()
        if getattr(vehicle, "vehicle_id", None) is None:
            vehicle.vehicle_id = self.new_vehicle_id()
        self._external_row(row, vehicle, int(vehicle.vehicle_id))
        self.objects_vehicles.append(vehicle)
        self.object_rows[id(vehicle)] = row
        self.changed()
        return row

    def remove_object(self, vehicle: Vehicle) -> None:
        """Take a user-added highway-env vehicle off the road (the ego stays)."""
        row = self.object_rows.get(id(vehicle))
        if not row:
            return
        del self.object_rows[id(vehicle)]
        self.objects_vehicles = [v for v in self.objects_vehicles if v is not vehicle]
        self.remove_row(row)

    def _external_row(self, row: int, vehicle: Vehicle, vehicle_id: int, brake_max: float = 6.0) -> None:
        """Row `row` becomes the mirror of `vehicle`, a car-class driver the kernels do not drive."""
        t = self.traffic
        t.f[row] = 0.0
        t.i[row] = 0
        t.i[row, I.ALIVE], t.i[row, I.VID], t.i[row, I.KIND] = 1, vehicle_id, KIND_CODE["normal"]
        t.i[row, I.VCLASS] = CLASSES.index("car")
        t.f[row, F.LENGTH], t.f[row, F.WIDTH] = vehicle.LENGTH, vehicle.WIDTH
        t.f[row, F.DIAG] = vehicle.diagonal
        t.i[row, I.EXTERNAL], t.i[row, I.HUMAN] = 1, 0
        t.f[row, F.BRAKE_MAX] = getattr(vehicle, "BRAKE_MAX", brake_max)
        self.mirror(vehicle, row)

    def view(self, row: int) -> Vehicle:
        """Row `row` as a highway-env vehicle: the object itself for a highway-env vehicle's row, else
        a live VehicleView (one per vehicle, kept while it is on the road)."""
        if row == 0 and self.objects_vehicles:
            return self.objects_vehicles[0]
        cached = self._view_cache.get(row)
        if cached is not None and cached.vehicle_id == self.traffic.i[row, I.VID]:
            return cached
        if self.traffic.i[row, I.EXTERNAL]:
            for v in self.objects_vehicles:
                if self.object_rows.get(id(v)) == row:
                    return v
        v = VehicleView(self, row)
        self._view_cache[row] = v
        return v

    def neighbour_vehicles(self, vehicle: Vehicle, lane_index: LaneIndex | None = None) -> tuple:
        """Road.neighbour_vehicles by the kernels' rule (traffic_kernels.neighbours_at), as views."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index or not 0 <= lane_index[2] < self.geometry.lanes:
            return None, None
        if self._members is None:  # the lanes' sorted members, once per tick
            t = self.traffic
            self._members = lane_members(t.f, t.i, self.geometry.lanes, self.geometry.lane_width)
        front, rear = neighbours_at(
            self._members, lane_index[2], float(vehicle.position[0]), self._row_of(vehicle)
        )
        return (self.view(int(front)) if front >= 0 else None), (self.view(int(rear)) if rear >= 0 else None)

    def _row_of(self, vehicle: Vehicle) -> int:
        if isinstance(vehicle, VehicleView) and vehicle.road is self:
            return vehicle.row
        return self.object_rows.get(id(vehicle), -1)

    def close_objects_to(
        self,
        vehicle: Vehicle,
        distance: float,
        count: int | None = None,
        see_behind: bool = True,
        sort: bool = True,
        vehicles_only: bool = False,
    ) -> list:
        """Road.close_objects_to, selecting rows on the arrays and viewing only those kept."""
        rows = self.traffic.alive_rows()
        me = self._row_of(vehicle)
        rows = rows[rows != me]
        f = self.traffic.f
        delta = gather(f, rows, (F.X, F.Y)) - np.asarray(vehicle.position, dtype=np.float64)
        lane_dist = f[rows, F.X] - float(vehicle.position[0])
        keep = np.sqrt(np.einsum("ij,ij->i", delta, delta)) < distance
        if not see_behind:
            keep &= -2 * vehicle.LENGTH < lane_dist
        rows, lane_dist = rows[keep], lane_dist[keep]
        if sort:
            order = np.argsort(np.abs(lane_dist), kind="stable")
            rows = rows[order]
        if count:
            rows = rows[:count]
        found = [self.view(int(r)) for r in rows]
        if not vehicles_only:
            found += [
                o
                for o in self.objects
                if np.linalg.norm(o.position - vehicle.position) < distance
                and -2 * vehicle.LENGTH < vehicle.lane_distance_to(o)
            ]
        return found

    # ----- one tick ----------------------------------------------------------------------------------

    def act(self) -> None:
        """Every driver decides: the highway-env vehicles through highway-env, the traffic in one
        kernel call."""
        for v in self._driven_objects():
            v.act()
        self._mirror_objects()
        t = self.traffic
        if self._events.shape[0] < t.capacity:
            self._events = np.zeros((t.capacity, N_EVENT))
        n = decide(t.f, t.i, self.geometry.lanes, self.geometry.lane_width, self._events)
        for e in self._events[:n]:
            self._cut_in_event(e)

    def step(self, dt: float) -> None:
        """Every vehicle moves, then collisions are resolved (the highway-env vehicles included)."""
        t = self.traffic
        move(t.f, t.i, self.geometry.lanes, self.geometry.lane_width, dt)
        for v in self._driven_objects():
            v.step(dt)
        self._mirror_objects()
        collide(t.f, t.i, dt)
        for k, v in enumerate(self.objects_vehicles):
            for obstacle in self.objects:  # highway-env road objects meet these vehicles (not the rows)
                v.handle_collisions(obstacle, dt)
            if k == 0 and not self.ego_external:
                self.sync_ego()
                continue
            row = self.object_rows[id(v)]
            if t.i[row, I.IMPACT]:
                v.impact = np.array((t.f[row, F.IMPACT_X], t.f[row, F.IMPACT_Y]))
                t.i[row, I.IMPACT] = 0
            v.crashed = bool(v.crashed or t.i[row, I.CRASHED])
        self.changed()

    def _driven_objects(self) -> list[Vehicle]:
        """The highway-env vehicles highway-env drives (all of them, but an autopilot ego)."""
        return self.objects_vehicles if self.ego_external else self.objects_vehicles[1:]

    def _mirror_objects(self) -> None:
        for v in self._driven_objects():
            self.mirror(v, self.object_rows[id(v)])

    def changed(self) -> None:
        """Forget the list of views and the lane members (the arrays moved on)."""
        self._views = None
        self._members = None

    def mirror_ego(self) -> None:
        """Write the ego object's state into row 0."""
        self.mirror(self.objects_vehicles[0], 0)

    def mirror(self, vehicle: Vehicle, row: int) -> None:
        """Write a highway-env vehicle's state into its row."""
        f, i = self.traffic.f[row], self.traffic.i[row]
        f[F.X], f[F.Y] = vehicle.position
        f[F.HEADING], f[F.SPEED] = vehicle.heading, vehicle.speed
        f[F.ACC] = (vehicle.action or {}).get("acceleration", 0.0)
        f[F.V0] = getattr(vehicle, "target_speed", vehicle.speed)
        lane = vehicle.lane_index[2]
        i[I.LANE] = lane
        target = getattr(vehicle, "target_lane_index", None)
        i[I.TARGET] = target[2] if target else lane
        i[I.CRASHED] = int(bool(vehicle.crashed))

    def sync_ego(self) -> None:
        """Copy row 0 (an autopilot ego) into the ego object."""
        ego = self.objects_vehicles[0]
        f, i = self.traffic.f[0], self.traffic.i[0]
        ego.position = np.array((f[F.X], f[F.Y]))
        ego.heading, ego.speed = float(f[F.HEADING]), float(f[F.SPEED])
        ego.action = {"steering": float(f[F.STEER]), "acceleration": float(f[F.ACC])}
        ego.crashed = bool(i[I.CRASHED])
        ego.lane_index = (*SEGMENT, int(i[I.LANE]))
        ego.lane = self.network.get_lane(ego.lane_index)
        if isinstance(ego, ControlledVehicle):
            ego.target_lane_index = (*SEGMENT, int(i[I.TARGET]))
        if isinstance(ego, MDPVehicle):
            ego.speed_index = ego.speed_to_index(ego.speed)
            ego.target_speed = ego.speed

    def _cut_in_event(self, e: np.ndarray) -> None:
        """Record a cut-in (as CutInBehaviour does) and draw the rogue's next attempt."""
        f, i = self.traffic.f, self.traffic.i
        row, follower = int(e[E.ROW]), int(e[E.FOLLOWER])
        f[row, F.CUT_NEXT] = cutin_wait(self.rngs[row], float(f[row, F.CUT_RATE]), float(f[row, F.CLOCK]))
        self.rogue_events.append(
            {
                "vehicle_id": int(i[row, I.VID]),
                "from_lane": int(e[E.FROM]),
                "to_lane": int(e[E.TO]),
                "gap_front": float(e[E.GAP_FRONT]),
                "gap_rear": float(e[E.GAP_REAR]),
                "follower_id": int(i[follower, I.VID]) if follower >= 0 else -1,
                "follower_braking": float(e[E.BRAKING]),
                "mobil_safe": bool(e[E.BRAKING] >= -f[row, F.SAFE_B]),
                "mobil_accepts": False,
            }
        )

    # ----- the tables ------------------------------------------------------------------------------

    def add_vehicle(
        self,
        vehicle_id: int,
        kind: str,
        vclass: str,
        lane: int,
        x: float,
        speed: float,
        params: dict[int, float],
        rng: np.random.Generator | None = None,
        row: int | None = None,
    ) -> int:
        """Write a new vehicle into a free row (or `row`); returns the row."""
        t = self.traffic
        row = t.free_row() if row is None else row
        c = VEHICLE_CLASSES[vclass]
        f, i = t.f[row], t.i[row]
        f[:] = 0.0
        i[:] = 0
        for col, value in params.items():
            f[col] = value
        y = self.geometry.lane_y(lane)
        f[F.X], f[F.Y], f[F.HEADING], f[F.SPEED] = x, y, 0.0, speed
        f[F.LENGTH], f[F.WIDTH] = c.length, c.width
        f[F.DIAG] = math.sqrt(c.length**2 + c.width**2)
        f[F.MOVE_START], f[F.MOVE_DUR] = -math.inf, f[F.LC_DUR] or 1.0
        # On its lane-keeping wander's path from the start (its clock is 0), heading as it steers
        # along it: no swerve onto the path in its first ticks.
        wander, wander_rate = lateral_reference(t.f, row)
        f[F.Y] += wander
        f[F.HEADING] = math.asin(min(max(wander_rate / speed, -1.0), 1.0)) if speed > 1e-2 else 0.0
        # highway-env's IDMVehicle starts its lane-change timer at a position-dependent phase.
        f[F.TIMER] = (x + y) * math.pi % IDMVehicle.LANE_CHANGE_DELAY
        i[I.ALIVE], i[I.VID], i[I.KIND], i[I.VCLASS] = (
            1,
            vehicle_id,
            KIND_CODE[kind],
            CLASSES.index(vclass),
        )
        i[I.HEAVY], i[I.HUMAN] = int(is_heavy(c)), 1
        i[I.LANE] = i[I.TARGET] = i[I.MOVE_LANE] = lane
        if rng is not None:
            self.rngs[row] = rng
        self.changed()
        return row

    def remove_row(self, row: int) -> None:
        """Take a vehicle off the road."""
        self.traffic.release(row)
        self.rngs.pop(row, None)
        self.changed()

    def set_ego_row(self, ego: Vehicle, external: bool, brake_max: float = 6.0) -> None:
        """Row 0 mirrors `ego` (external: highway-env steps it; otherwise row 0 is an autopilot driver
        whose parameters were written by add_vehicle, and the object follows the row)."""
        self.ego_external = external
        t = self.traffic
        t.i[0, I.ALIVE], t.i[0, I.VID], t.i[0, I.KIND] = 1, 0, KIND_CODE["normal"]
        t.i[0, I.VCLASS] = CLASSES.index("car")
        t.f[0, F.LENGTH], t.f[0, F.WIDTH] = ego.LENGTH, ego.WIDTH
        t.f[0, F.DIAG] = ego.diagonal
        if external:
            t.i[0, I.EXTERNAL], t.i[0, I.HUMAN] = 1, 0
            t.f[0, F.BRAKE_MAX] = getattr(ego, "BRAKE_MAX", brake_max)
            self.mirror_ego()
        self.changed()

    def rows_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, table) of every vehicle: x, lane, target lane, length, speed, crashed, y, width per row."""
        rows = self.traffic.alive_rows()
        f, i = self.traffic.f[rows], self.traffic.i[rows]
        columns = [f[:, F.X], i[:, I.LANE], i[:, I.TARGET], f[:, F.LENGTH], f[:, F.SPEED], i[:, I.CRASHED]]
        table = np.stack(columns + [f[:, F.Y], f[:, F.WIDTH]], axis=1).astype(np.float64)
        return rows, table


__all__ = ["ArrayRoad", "VehicleGone", "VehicleView"]
