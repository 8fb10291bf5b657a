"""Live views: a traffic row seen as a highway-env vehicle, read from the tables when asked."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.traffic_arrays import CLASSES, KIND_CODE, KINDS, F, I

if TYPE_CHECKING:
    from roguesim.envs.array_road import ArrayRoad

SEGMENT = ("0", "1")  # the straight road's only segment (highway-env's straight_road_network)


class VehicleGone(RuntimeError):
    """A VehicleView read after its vehicle left the road (recycled or removed)."""


def _live(read: Callable[[VehicleView, int], Any], name: str) -> property:
    """A read-only attribute of a view, read from its vehicle's row at access time."""

    def get(view: VehicleView) -> Any:
        return read(view, view.row_now())

    def refuse(view: VehicleView, value: Any) -> None:
        raise AttributeError(
            f"VehicleView.{name} is read-only: the traffic tables (road.traffic) are the state"
        )

    return property(get, refuse, doc=f"The vehicle's {name}, read from its row when asked.")


def _float(column: int, name: str) -> property:
    return _live(lambda v, r: float(v.road.traffic.f[r, column]), name)


def _lane(column: int, name: str) -> property:
    return _live(lambda v, r: (*SEGMENT, int(v.road.traffic.i[r, column])), name)


class VehicleView(IDMVehicle):
    """One traffic row seen as a highway-env IDMVehicle (for observations, rendering, user code).

    A view is live: every attribute is read from its vehicle's row when it is asked for, so a view
    kept across steps follows its vehicle; once that vehicle has left the road (recycled: its row
    now holds another vehicle) reading it raises VehicleGone. Views are read-only (the tables are the
    state) and cheap: made when first asked for, a road reference and two ints.
    """

    MIN_SPEED = 0.0
    hit = False
    impact = None
    collidable = solid = check_collisions = True
    route = None
    prediction_type = "constant_steering"
    enable_lane_change = True

    def __init__(self, road: ArrayRoad, row: int) -> None:  # no IDMVehicle.__init__: nothing to copy
        self.road = road
        self.row = row
        self.vehicle_id = int(road.traffic.i[row, I.VID])
        self.log: list = []
        self.history: deque = deque(maxlen=Vehicle.HISTORY_SIZE)

    def row_now(self) -> int:
        """The view's row, checked to still hold its vehicle (VehicleGone otherwise)."""
        i = self.road.traffic.i
        row = self.row
        if row >= i.shape[0] or not i[row, I.ALIVE] or i[row, I.VID] != self.vehicle_id:
            raise VehicleGone(
                f"vehicle {self.vehicle_id} has left the road (recycled or removed): its view is stale"
            )
        return row

    @property
    def alive(self) -> bool:
        """Whether the vehicle is still on the road (its view can be read)."""
        i = self.road.traffic.i
        return bool(self.row < i.shape[0] and i[self.row, I.ALIVE] and i[self.row, I.VID] == self.vehicle_id)

    position = _live(lambda v, r: v.road.traffic.f[r, [F.X, F.Y]], "position")
    heading = _float(F.HEADING, "heading")
    speed = _float(F.SPEED, "speed")
    LENGTH = _float(F.LENGTH, "LENGTH")
    WIDTH = _float(F.WIDTH, "WIDTH")
    diagonal = _float(F.DIAG, "diagonal")
    target_speed = _float(F.V0, "target_speed")
    MAX_SPEED = _float(F.VMAX, "MAX_SPEED")
    ACC_MAX = _float(F.ACC_MAX, "ACC_MAX")
    BRAKE_MAX = _float(F.BRAKE_MAX, "BRAKE_MAX")
    COMFORT_ACC_MAX = _float(F.A, "COMFORT_ACC_MAX")
    COMFORT_ACC_MIN = _live(lambda v, r: -float(v.road.traffic.f[r, F.B]), "COMFORT_ACC_MIN")
    TIME_WANTED = _float(F.T, "TIME_WANTED")
    JAM_DISTANCE = _float(F.S0, "JAM_DISTANCE")
    POLITENESS = _float(F.POLITE, "POLITENESS")
    timer = _float(F.TIMER, "timer")
    lane_index = _lane(I.LANE, "lane_index")
    target_lane_index = _lane(I.TARGET, "target_lane_index")
    lane = _live(lambda v, r: v.road.network.get_lane((*SEGMENT, int(v.road.traffic.i[r, I.LANE]))), "lane")
    crashed = _live(lambda v, r: bool(v.road.traffic.i[r, I.CRASHED]), "crashed")
    action = _live(
        lambda v, r: {
            "steering": float(v.road.traffic.f[r, F.STEER]),
            "acceleration": float(v.road.traffic.f[r, F.ACC]),
        },
        "action",
    )
    vehicle_class = _live(lambda v, r: CLASSES[int(v.road.traffic.i[r, I.VCLASS])], "vehicle_class")
    behaviour = _live(lambda v, r: KINDS[int(v.road.traffic.i[r, I.KIND])], "behaviour")
    is_rogue = _live(lambda v, r: KINDS[int(v.road.traffic.i[r, I.KIND])] != "normal", "is_rogue")
    color = _live(
        lambda v, r: v.road.rogue_color if v.road.traffic.i[r, I.KIND] != KIND_CODE["normal"] else None,
        "color",
    )

    def act(self, action: dict | str | None = None) -> None:
        """Views do not drive: the kernels do."""

    def step(self, dt: float) -> None:
        """Views do not move: the kernels do."""

    def __repr__(self) -> str:
        state = "" if self.alive else ", gone"
        return f"VehicleView(vehicle_id={self.vehicle_id}, row={self.row}{state})"
