"""The array engine behind highway-env's Road: traffic in `TrafficArrays`, stepped by compiled kernels.

`ArrayRoad` is a highway-env `Road` whose traffic lives in arrays; the ego stays a highway-env
vehicle (any action type), mirrored into row 0 every tick so the traffic sees it. What highway-env
asks of a road (`vehicles`, `neighbour_vehicles`, `close_objects_to`) is answered with
`VehicleView`s: read-only snapshots of a row, made only when asked and valid for the current tick.
Everything that reads the whole traffic (observation, prediction, logging) reads `arrays()` instead.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.config import VEHICLE_CLASSES, VehicleClass
from roguesim.envs.drivers import DRIVER_MODEL, DriverModel, cutin_wait, draw_behaviour, draw_driver, is_heavy
from roguesim.envs.traffic_arrays import (
    CLASSES,
    E_BRAKING,
    E_FOLLOWER,
    E_FROM,
    E_GAP_FRONT,
    E_GAP_REAR,
    E_ROW,
    E_TO,
    F_A,
    F_ACC,
    F_ACC_MAX,
    F_ATH,
    F_B,
    F_BIAS,
    F_BRAKE_MAX,
    F_CLOCK,
    F_CUT_CLEAR,
    F_CUT_DUR,
    F_CUT_NEXT,
    F_CUT_RATE,
    F_CUT_TGAP,
    F_DIAG,
    F_HEADING,
    F_IMPACT_X,
    F_IMPACT_Y,
    F_LATE_B,
    F_LC_DELAY,
    F_LC_DUR,
    F_LENGTH,
    F_MOVE_DUR,
    F_MOVE_START,
    F_N1_AMP,
    F_N1_PH,
    F_N1_W,
    F_N2_AMP,
    F_N2_PH,
    F_N2_W,
    F_POLITE,
    F_RIGHT_LOOK,
    F_S0,
    F_SAFE_B,
    F_SPEED,
    F_STEER,
    F_T,
    F_TIMER,
    F_V0,
    F_VMAX,
    F_WIDTH,
    F_X,
    F_Y,
    I_ALIVE,
    I_CRASHED,
    I_EXTERNAL,
    I_HEAVY,
    I_HUMAN,
    I_IMPACT,
    I_KIND,
    I_LANE,
    I_MOVE_LANE,
    I_TARGET,
    I_VCLASS,
    I_VID,
    KIND_CODE,
    KINDS,
    N_EVENT,
    RoadGeometry,
    TrafficArrays,
    gather,
)
from roguesim.envs.traffic_kernels import collide, decide, lane_members, move, neighbours_at

_SEGMENT = ("0", "1")  # the straight road's only segment (highway-env's straight_road_network)


def driver_row(
    rng: np.random.Generator,
    vclass: VehicleClass,
    kind: str,
    target_speed: float,
    rogue: dict,
    speed_limit: float,
    lane_width: float,
    model: DriverModel = DRIVER_MODEL,
) -> dict[int, float]:
    """The float columns of one new driver: the parameters both engines draw (drivers.draw_driver,
    then vehicles.draw_behaviour for a rogue, on `rng`), under the table's column names."""
    p = draw_driver(rng, vclass, target_speed, model)
    if kind != "normal":
        p.update(
            draw_behaviour(rng, kind, rogue, speed_limit, lane_width, vclass.width, p["COMFORT_ACC_MAX"])
        )
    row = {
        F_BRAKE_MAX: p["BRAKE_MAX"],
        F_ACC_MAX: vclass.acc_max,
        F_B: -vclass.comfort_acc_min,
        F_V0: p.get("target_speed", target_speed),
        F_VMAX: p.get("MAX_SPEED", Vehicle.MAX_SPEED),
        F_LC_DELAY: p.get("LANE_CHANGE_DELAY", IDMVehicle.LANE_CHANGE_DELAY),
        F_LATE_B: p.get("late_braking", 0.0),
    }
    row.update({col: p[name] for name, col in _DRIVER_COLUMNS.items()})
    row.update({col: p.get(name, 0.0) for name, col in _CUTIN_COLUMNS.items()})
    # Lateral sinusoids: the lane-keeping wander, or a zig-zag's single one (w = 2 pi / period, as
    # ZigZagBehaviour computes it).
    if kind == "zigzag":
        waves = ((p["zigzag_amplitude"], 2.0 * math.pi / p["zigzag_period"], p["zigzag_phase"]),)
    else:
        waves = p["lane_noise"]
    for k, cols in enumerate(((F_N1_AMP, F_N1_W, F_N1_PH), (F_N2_AMP, F_N2_W, F_N2_PH))):
        row.update(zip(cols, waves[k] if k < len(waves) else (0.0, 0.0, 0.0)))
    return row


# Driver parameters (drivers.draw_driver's names) and the columns that hold them.
_DRIVER_COLUMNS = {
    "COMFORT_ACC_MAX": F_A,
    "TIME_WANTED": F_T,
    "JAM_DISTANCE": F_S0,
    "POLITENESS": F_POLITE,
    "KEEP_RIGHT_BIAS": F_BIAS,
    "LANE_CHANGE_MIN_ACC_GAIN": F_ATH,
    "SAFE_BRAKING": F_SAFE_B,
    "RIGHT_LOOKAHEAD": F_RIGHT_LOOK,
    "LANE_CHANGE_DURATION": F_LC_DUR,
}
_CUTIN_COLUMNS = {
    "cutin_rate": F_CUT_RATE,
    "cutin_clearance": F_CUT_CLEAR,
    "cutin_time_gap": F_CUT_TGAP,
    "cutin_duration": F_CUT_DUR,
    "next_cutin": F_CUT_NEXT,
}


class VehicleView(IDMVehicle):
    """A read-only snapshot of one traffic row as a highway-env vehicle (for observations, rendering)."""

    def act(self, action: dict | str = None) -> None:
        """Views do not drive: the kernels do."""

    def step(self, dt: float) -> None:
        """Views do not move: the kernels do."""


class ArrayRoad(Road):
    """A straight multi-lane Road whose traffic is stepped on arrays; `objects_vehicles` are the
    highway-env vehicles on it (the ego), row 0 of the tables mirrors the first of them."""

    def __init__(self, *args, geometry: RoadGeometry, rogue_color: tuple, **kwargs) -> None:
        self.traffic = TrafficArrays()
        self.geometry = geometry
        self.rogue_color = rogue_color
        self.rngs: dict[int, np.random.Generator] = {}  # row -> the cut-in rogue's own stream
        self.objects_vehicles: list[Vehicle] = []
        self.ego_external = True  # False: the ego is an autopilot row, its object only mirrors it
        self.rogue_events: list[dict] = []
        self._events = np.zeros((16, N_EVENT))
        self._views: list[Vehicle] | None = None
        self._view_cache: dict[int, VehicleView] = {}
        self._members: tuple | None = None
        super().__init__(*args, **kwargs)

    # ----- highway-env's Road interface ----------------------------------------------------------------

    @property
    def vehicles(self) -> list[Vehicle]:
        """The ego, then a view of every traffic row (made when asked, once per tick)."""
        if self._views is None:
            rows = self.traffic.alive_rows()
            self._views = list(self.objects_vehicles) + [self.view(int(r)) for r in rows if r != 0]
        return self._views

    @vehicles.setter
    def vehicles(self, vehicles: list[Vehicle]) -> None:
        self.objects_vehicles = [v for v in vehicles if not isinstance(v, VehicleView)]
        self._views = None

    def view(self, row: int) -> Vehicle:
        """Row `row` as a highway-env vehicle (the ego object for row 0)."""
        if row == 0 and self.objects_vehicles:
            return self.objects_vehicles[0]
        cached = self._view_cache.get(row)
        if cached is not None:
            return cached
        f, i = self.traffic.f[row], self.traffic.i[row]
        v = VehicleView.__new__(VehicleView)
        v.road = self
        v.position = np.array((f[F_X], f[F_Y]))
        v.heading, v.speed = float(f[F_HEADING]), float(f[F_SPEED])
        v.LENGTH, v.WIDTH, v.diagonal = float(f[F_LENGTH]), float(f[F_WIDTH]), float(f[F_DIAG])
        v.lane_index = (*_SEGMENT, int(i[I_LANE]))
        v.lane = self.network.get_lane(v.lane_index)
        v.target_lane_index = (*_SEGMENT, int(i[I_TARGET]))
        v.target_speed, v.MAX_SPEED, v.MIN_SPEED = float(f[F_V0]), float(f[F_VMAX]), 0.0
        # The driver's parameters under highway-env's (and envs.drivers') attribute names.
        v.ACC_MAX, v.BRAKE_MAX = float(f[F_ACC_MAX]), float(f[F_BRAKE_MAX])
        v.COMFORT_ACC_MAX, v.COMFORT_ACC_MIN = float(f[F_A]), -float(f[F_B])
        v.TIME_WANTED, v.JAM_DISTANCE, v.POLITENESS = float(f[F_T]), float(f[F_S0]), float(f[F_POLITE])
        v.action = {"steering": float(f[F_STEER]), "acceleration": float(f[F_ACC])}
        v.crashed, v.hit, v.impact = bool(i[I_CRASHED]), False, None
        v.collidable = v.solid = v.check_collisions = True
        v.log, v.history, v.route, v.prediction_type = (
            [],
            deque(maxlen=Vehicle.HISTORY_SIZE),
            None,
            "constant_steering",
        )
        v.enable_lane_change, v.timer = True, float(f[F_TIMER])
        v.vehicle_id = int(i[I_VID])
        v.vehicle_class, v.behaviour = CLASSES[int(i[I_VCLASS])], KINDS[int(i[I_KIND])]
        v.is_rogue = v.behaviour != "normal"
        v.color = self.rogue_color if v.is_rogue else None
        self._view_cache[row] = v
        return v

    def neighbour_vehicles(self, vehicle: Vehicle, lane_index: LaneIndex = None):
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
        if self.objects_vehicles and vehicle is self.objects_vehicles[0]:
            return 0
        if isinstance(vehicle, VehicleView):
            for row, v in self._view_cache.items():
                if v is vehicle:
                    return row
        return -1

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
        delta = gather(f, rows, (F_X, F_Y)) - np.asarray(vehicle.position, dtype=np.float64)
        lane_dist = f[rows, F_X] - float(vehicle.position[0])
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
        """Every driver decides: the ego through highway-env, the traffic in one kernel call."""
        if self.ego_external:
            for v in self.objects_vehicles:
                v.act()
            self.mirror_ego()
        t = self.traffic
        if self._events.shape[0] < t.capacity:
            self._events = np.zeros((t.capacity, N_EVENT))
        n = decide(t.f, t.i, self.geometry.lanes, self.geometry.lane_width, self._events)
        for e in self._events[:n]:
            self._cut_in_event(e)

    def step(self, dt: float) -> None:
        """Every vehicle moves, then collisions are resolved (ego included)."""
        t = self.traffic
        move(t.f, t.i, self.geometry.lanes, self.geometry.lane_width, dt)
        if self.ego_external:
            for v in self.objects_vehicles:
                v.step(dt)
            self.mirror_ego()
        collide(t.f, t.i, dt)
        if self.objects_vehicles:
            ego = self.objects_vehicles[0]
            for obstacle in self.objects:  # highway-env road objects meet the ego (not the traffic rows)
                ego.handle_collisions(obstacle, dt)
            if self.ego_external:
                if t.i[0, I_IMPACT]:
                    ego.impact = np.array((t.f[0, F_IMPACT_X], t.f[0, F_IMPACT_Y]))
                    t.i[0, I_IMPACT] = 0
                ego.crashed = bool(ego.crashed or t.i[0, I_CRASHED])
            else:
                self.sync_ego()
        self.changed()

    def changed(self) -> None:
        """Forget the views (the arrays moved on)."""
        self._views = None
        self._view_cache = {}
        self._members = None

    def mirror_ego(self) -> None:
        """Write the ego object's state into row 0."""
        ego = self.objects_vehicles[0]
        f, i = self.traffic.f[0], self.traffic.i[0]
        f[F_X], f[F_Y] = ego.position
        f[F_HEADING], f[F_SPEED] = ego.heading, ego.speed
        f[F_ACC] = (ego.action or {}).get("acceleration", 0.0)
        f[F_V0] = getattr(ego, "target_speed", ego.speed)
        lane = ego.lane_index[2]
        i[I_LANE] = lane
        target = getattr(ego, "target_lane_index", None)
        i[I_TARGET] = target[2] if target else lane
        i[I_CRASHED] = int(bool(ego.crashed))

    def sync_ego(self) -> None:
        """Copy row 0 (an autopilot ego) into the ego object."""
        ego = self.objects_vehicles[0]
        f, i = self.traffic.f[0], self.traffic.i[0]
        ego.position = np.array((f[F_X], f[F_Y]))
        ego.heading, ego.speed = float(f[F_HEADING]), float(f[F_SPEED])
        ego.action = {"steering": float(f[F_STEER]), "acceleration": float(f[F_ACC])}
        ego.crashed = bool(i[I_CRASHED])
        ego.lane_index = (*_SEGMENT, int(i[I_LANE]))
        ego.lane = self.network.get_lane(ego.lane_index)
        if isinstance(ego, ControlledVehicle):
            ego.target_lane_index = (*_SEGMENT, int(i[I_TARGET]))

    def _cut_in_event(self, e: np.ndarray) -> None:
        """Record a cut-in (as CutInBehaviour does) and draw the rogue's next attempt."""
        f, i = self.traffic.f, self.traffic.i
        row, follower = int(e[E_ROW]), int(e[E_FOLLOWER])
        f[row, F_CUT_NEXT] = cutin_wait(self.rngs[row], float(f[row, F_CUT_RATE]), float(f[row, F_CLOCK]))
        self.rogue_events.append(
            {
                "vehicle_id": int(i[row, I_VID]),
                "from_lane": int(e[E_FROM]),
                "to_lane": int(e[E_TO]),
                "gap_front": float(e[E_GAP_FRONT]),
                "gap_rear": float(e[E_GAP_REAR]),
                "follower_id": int(i[follower, I_VID]) if follower >= 0 else -1,
                "follower_braking": float(e[E_BRAKING]),
                "mobil_safe": bool(e[E_BRAKING] >= -f[row, F_SAFE_B]),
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
        f[F_X], f[F_Y], f[F_HEADING], f[F_SPEED] = x, y, 0.0, speed
        f[F_LENGTH], f[F_WIDTH] = c.length, c.width
        f[F_DIAG] = math.sqrt(c.length**2 + c.width**2)
        f[F_MOVE_START], f[F_MOVE_DUR] = -math.inf, f[F_LC_DUR] or 1.0
        # highway-env's IDMVehicle starts its lane-change timer at a position-dependent phase.
        f[F_TIMER] = (x + y) * math.pi % IDMVehicle.LANE_CHANGE_DELAY
        i[I_ALIVE], i[I_VID], i[I_KIND], i[I_VCLASS] = (
            1,
            vehicle_id,
            KIND_CODE[kind],
            CLASSES.index(vclass),
        )
        i[I_HEAVY], i[I_HUMAN] = int(is_heavy(c)), 1
        i[I_LANE] = i[I_TARGET] = i[I_MOVE_LANE] = lane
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
        t.i[0, I_ALIVE], t.i[0, I_VID], t.i[0, I_KIND] = 1, 0, KIND_CODE["normal"]
        t.i[0, I_VCLASS] = CLASSES.index("car")
        t.f[0, F_LENGTH], t.f[0, F_WIDTH] = ego.LENGTH, ego.WIDTH
        t.f[0, F_DIAG] = ego.diagonal
        if external:
            t.i[0, I_EXTERNAL], t.i[0, I_HUMAN] = 1, 0
            t.f[0, F_BRAKE_MAX] = getattr(ego, "BRAKE_MAX", brake_max)
            self.mirror_ego()
        self.changed()

    def rows_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, table) of every vehicle: x, lane, target lane, length, speed, crashed per row."""
        rows = self.traffic.alive_rows()
        f, i = self.traffic.f[rows], self.traffic.i[rows]
        table = np.stack(
            [f[:, F_X], i[:, I_LANE], i[:, I_TARGET], f[:, F_LENGTH], f[:, F_SPEED], i[:, I_CRASHED]], axis=1
        ).astype(np.float64)
        return rows, table


__all__ = ["ArrayRoad", "VehicleView", "driver_row"]
