"""Vehicle labels and sizes, and the scenario's vehicle classes: human drivers and four rogue behaviours.

Every class exists twice with the same driving code: on highway-env's IDMVehicle (`fast: False`)
and on the scenario's FastIDMVehicle (`fast: True`), e.g. `ZigZagVehicle` and `FastZigZagVehicle`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.config import VehicleClass
from roguesim.envs.drivers import HumanDriver, draw
from roguesim.envs.fast_vehicle import FastIDMVehicle


def label(vehicle: Vehicle, vehicle_id: int, behaviour: str, is_rogue: bool, vehicle_class: str) -> None:
    """Attach the scenario's per-vehicle labels."""
    vehicle.vehicle_id = vehicle_id
    vehicle.vehicle_class = vehicle_class
    vehicle.is_rogue = is_rogue
    vehicle.behaviour = behaviour


def apply_class(vehicle: IDMVehicle, vclass: VehicleClass) -> None:
    """Give an IDM vehicle its class's body size and IDM accelerations (instance attributes)."""
    vehicle.LENGTH = vclass.length
    vehicle.WIDTH = vclass.width
    vehicle.diagonal = np.sqrt(vehicle.LENGTH**2 + vehicle.WIDTH**2)  # as RoadObject.__init__ does
    vehicle.ACC_MAX = vclass.acc_max
    vehicle.COMFORT_ACC_MAX = vclass.comfort_acc_max
    vehicle.COMFORT_ACC_MIN = vclass.comfort_acc_min
    # No reversing on a highway: IDM queueing behind a wreck otherwise drives speeds negative
    # (Vehicle.MIN_SPEED is -40 m/s) and vehicles back into the ones behind.
    vehicle.MIN_SPEED = 0.0


ZIGZAG_LANE_MARGIN = 0.05  # [m] a weaver's body stays this far inside its lane lines


def cutin_wait(rng: np.random.Generator, rate: float, clock: float) -> float:
    """The time of a cut-in rogue's next attempt: a Poisson process of `rate` per second."""
    return math.inf if rate <= 0 else clock + float(rng.exponential(1.0 / rate))


def draw_behaviour(
    rng: np.random.Generator,
    kind: str,
    settings: dict,
    speed_limit: float,
    lane_width: float,
    width: float,
    comfort_acc_max: float,
) -> dict[str, Any]:
    """A rogue's behaviour parameters from `settings` (config["rogue"]), drawn with `rng` after its
    driver's (drivers.draw_driver), under the names the behaviour classes' attributes have; both
    engines take a rogue from here. `comfort_acc_max` is the driver's drawn IDM a."""
    if kind == "zigzag":
        s = settings["zigzag"]
        room = (lane_width - width) / 2 - ZIGZAG_LANE_MARGIN
        return {
            "zigzag_amplitude": min(draw(rng, s["amplitude"]), max(room, 0.0)),
            "lane_noise": (),
            "zigzag_period": draw(rng, s["period"]),
            "zigzag_phase": float(rng.uniform(0.0, 2.0 * math.pi)),
        }
    if kind == "cutin":
        s = settings["cutin"]
        params = {
            "cutin_rate": draw(rng, s["rate"]),
            "cutin_clearance": draw(rng, s["min_clearance"]),
            "cutin_time_gap": draw(rng, s["min_time_gap"]),
            "cutin_duration": draw(rng, s["duration"]),
        }
        params["next_cutin"] = cutin_wait(rng, params["cutin_rate"], 0.0)  # the driver's clock starts at 0
        return params
    if kind == "speeding":
        s = settings["speeding"]
        # Passes briskly on either side, into tighter gaps, and checks for a gap twice a second.
        return {
            "target_speed": draw(rng, s["speed_factor"]) * speed_limit,
            "MAX_SPEED": float(s["max_speed"]),
            "COMFORT_ACC_MAX": comfort_acc_max * 1.5,
            "POLITENESS": 0.0,
            "KEEP_RIGHT_BIAS": 0.0,
            "LANE_CHANGE_MIN_ACC_GAIN": 0.1,
            "SAFE_BRAKING": 3.0,
            "LANE_CHANGE_DELAY": 0.5,
            "RIGHT_LOOKAHEAD": 0.0,
        }
    if kind == "tailgating":
        s = settings["tailgating"]
        return {
            "TIME_WANTED": draw(rng, s["time_wanted"]),
            "JAM_DISTANCE": draw(rng, s["jam_distance"]),
            "target_speed": draw(rng, s["speed_factor"]) * speed_limit,
            "LANE_CHANGE_MIN_ACC_GAIN": 1.0,  # rather sits on a bumper than passes
            "late_braking": draw(rng, s["approach_braking"]),
        }
    return {}


class RogueBehaviour:
    """Common state of a rogue vehicle: its own RNG stream (the driver's clock is HumanDriver's)."""

    behaviour = "rogue"

    def setup_rogue(self, rng: np.random.Generator, settings: dict, speed_limit: float) -> None:
        """Draw this vehicle's behaviour parameters from `settings` with `rng` (draw_behaviour's)."""
        self.rogue_rng = rng
        lane_width = getattr(self.lane, "width", 4.0)
        params = draw_behaviour(
            rng, self.behaviour, settings, speed_limit, lane_width, self.WIDTH, self.COMFORT_ACC_MAX
        )
        for name, value in params.items():
            setattr(self, name, value)


class ZigZagBehaviour(RogueBehaviour):
    """Weaves inside its lane: the lateral reference is a sinusoid (instead of the human wander) whose
    amplitude keeps the body inside the lane (ZIGZAG_LANE_MARGIN from its lines)."""

    behaviour = "zigzag"

    def lateral_reference(self) -> tuple[float, float]:
        """The lane-change glide plus `amplitude * sin(2 pi t / period + phase)`."""
        offset, rate = super().lateral_reference()
        w = 2.0 * math.pi / self.zigzag_period
        a = w * self.clock + self.zigzag_phase
        return offset + self.zigzag_amplitude * math.sin(a), rate + self.zigzag_amplitude * w * math.cos(a)


class CutInBehaviour(RogueBehaviour):
    """At random times cuts into an adjacent-lane gap MOBIL refuses (but its body fits), abruptly and
    without aborting; otherwise drives as its human driver (MOBIL)."""

    behaviour = "cutin"
    _cutting_in = False

    def _draw_wait(self) -> float:
        return cutin_wait(self.rogue_rng, self.cutin_rate, self.clock)

    def _lane_change_duration(self) -> float:
        return self.cutin_duration if self._cutting_in else self.LANE_CHANGE_DURATION

    def change_lane_policy(self) -> None:
        if self._cutting_in:
            if self.clock - self._move_start < self._move_duration:
                return  # committed: no abort
            self._cutting_in = False
        if self.clock - self._move_start >= self._move_duration and self.clock >= self.next_cutin:
            if self.speed >= 1 and self._cut_in():
                self.next_cutin = self._draw_wait()
                return
            self.next_cutin = self.clock + 1.0  # no gap to cut into now: look again in a second
        super().change_lane_policy()

    def _gap(self, other: Vehicle | None, ahead: bool) -> float:
        """Bumper-to-bumper distance to `other` along the current lane (inf when there is none)."""
        if other is None:
            return math.inf
        d = self.lane_distance_to(other)
        return (d if ahead else -d) - (self.LENGTH + other.LENGTH) / 2

    def _cut_in(self) -> bool:
        """Into the adjacent-lane gap MOBIL refuses that puts the new follower closest to a collision
        it can still avoid: `min_clearance` and `min_time_gap` ahead and behind, and a stop within
        70 % of the follower's emergency braking. Records the event on the road."""
        best = None
        for lane_index in self.road.network.side_lanes(self.lane_index):
            if not self.lane_allowed(lane_index):
                continue
            if not self.road.network.get_lane(lane_index).is_reachable_from(self.position):
                continue
            front, rear = self.road.neighbour_vehicles(self, lane_index)
            gap_front, gap_rear = self._gap(front, True), self._gap(rear, False)
            v_rear = rear.speed if rear is not None else 0.0
            need_front = max(self.cutin_clearance, self.cutin_time_gap * self.speed)
            need_rear = max(self.cutin_clearance, self.cutin_time_gap * v_rear)
            if gap_front < need_front or gap_rear < need_rear:
                continue
            closing = v_rear - self.speed
            brake = getattr(rear, "BRAKE_MAX", 6.0)
            room = gap_rear - 1.0
            if closing > 0 and (room <= 0 or closing * closing / (2 * room) > 0.7 * brake):
                continue  # the follower could not stop in time
            if self.mobil(lane_index):
                continue  # an ordinary lane change, not a cut-in
            # The sooner the follower would reach us (time headway, or time to collision when closing).
            urgency = gap_rear / max(closing, 0.0) if closing > 0 else gap_rear / max(v_rear, 1.0) + 10.0
            if best is None or urgency < best[0]:
                best = (urgency, lane_index, gap_front, gap_rear, front, rear)
        if best is None:
            return False
        best = best[1:]
        lane_index, gap_front, gap_rear, front, rear = best
        imposed = float(self.acceleration(rear, self)) if rear is not None else 0.0
        event = {
            "vehicle_id": getattr(self, "vehicle_id", -1),
            "from_lane": int(self.lane_index[2]),
            "to_lane": int(lane_index[2]),
            "gap_front": gap_front,
            "gap_rear": gap_rear,
            "follower_id": getattr(rear, "vehicle_id", -1) if rear is not None else -1,
            "follower_braking": imposed,
            "mobil_safe": imposed >= -self.SAFE_BRAKING,
            "mobil_accepts": False,
        }
        events = getattr(self.road, "rogue_events", None)
        if events is not None:
            events.append(event)
        self._cutting_in = True
        self.target_lane_index = lane_index
        return True


class SpeedingBehaviour(RogueBehaviour):
    """Wants a speed well above the limit, passes impolitely; its own MAX_SPEED is lifted."""

    behaviour = "speeding"


class TailgatingBehaviour(RogueBehaviour):
    """Follows with a much shorter IDM time headway and jam distance than normal drivers."""

    behaviour = "tailgating"

    def _gap_ratio(self, v: float, v_front: float, gap: float) -> float:
        """s*/s with a late, hard approach: closing in at dv, the planned braking distance is the
        kinematic dv^2 / (2 b_late) instead of IDM's v dv / (2 sqrt(a b)), so the time to collision
        dips to about 1-2 s on every approach (IDM keeps it above v / (2 sqrt(a b)), 3-4 s)."""
        dv = v - v_front
        dynamic = v * self.TIME_WANTED + (dv * dv / (2.0 * self.late_braking) if dv > 0 else 0.0)
        s_star = self.JAM_DISTANCE + (dynamic if dynamic > 0 else 0.0)
        return s_star / (gap if gap > 0.1 else 0.1)


# ----- the scenario's vehicle classes, on both bases --------------------------------------------


class NormalVehicle(HumanDriver, IDMVehicle):
    """A human driver on highway-env's IDMVehicle."""

    behaviour = "normal"


class ZigZagVehicle(ZigZagBehaviour, NormalVehicle):
    """A weaving driver (stock base)."""


class CutInVehicle(CutInBehaviour, NormalVehicle):
    """A cutting-in driver (stock base)."""


class SpeedingVehicle(SpeedingBehaviour, NormalVehicle):
    """A speeding driver (stock base)."""


class TailgatingVehicle(TailgatingBehaviour, NormalVehicle):
    """A tailgating driver (stock base)."""


class FastNormalVehicle(HumanDriver, FastIDMVehicle):
    """A human driver on the scenario's FastIDMVehicle."""

    behaviour = "normal"


class FastZigZagVehicle(ZigZagBehaviour, FastNormalVehicle):
    """A weaving driver (fast base)."""


class FastCutInVehicle(CutInBehaviour, FastNormalVehicle):
    """A cutting-in driver (fast base)."""


class FastSpeedingVehicle(SpeedingBehaviour, FastNormalVehicle):
    """A speeding driver (fast base)."""


class FastTailgatingVehicle(TailgatingBehaviour, FastNormalVehicle):
    """A tailgating driver (fast base)."""


STOCK_CLASSES: dict[str, type[IDMVehicle]] = {
    "normal": NormalVehicle,
    "zigzag": ZigZagVehicle,
    "cutin": CutInVehicle,
    "speeding": SpeedingVehicle,
    "tailgating": TailgatingVehicle,
}
FAST_CLASSES: dict[str, type[IDMVehicle]] = {
    "normal": FastNormalVehicle,
    "zigzag": FastZigZagVehicle,
    "cutin": FastCutInVehicle,
    "speeding": FastSpeedingVehicle,
    "tailgating": FastTailgatingVehicle,
}


def vehicle_classes(fast: bool) -> dict[str, type[IDMVehicle]]:
    """Behaviour name ("normal" or a rogue label) to class: on FastIDMVehicle or on stock IDMVehicle."""
    return FAST_CLASSES if fast else STOCK_CLASSES
