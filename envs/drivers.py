"""Human drivers: IDM on bumper-to-bumper gaps, keep-right MOBIL and lateral noise, drawn per driver.

`HumanDriver` is a mixin over highway-env's IDMVehicle (or the scenario's FastIDMVehicle) that
replaces its longitudinal and lateral decisions:
- the improved IDM (IIDM, Treiber & Kesting 2013) on the bumper-to-bumper gap s, with the desired
  gap s* = s0 + max(0, v T + v dv / (2 sqrt(a b))) net of both bodies; the command is clipped to
  [-brake_max, acc_max] (emergency braking above the comfortable b);
- MOBIL with the keep-right bias of European traffic rules (Kesting, Treiber, Helbing 2007): a change
  to the left needs `bias` more advantage, a change to the right `bias` less; the new follower's own
  IDM parameters judge the braking imposed; heavy classes never enter the leftmost lane;
- lane changes follow a minimum-jerk lateral path of a per-driver duration, and lane keeping a
  slowly wandering offset (two sinusoids), tracked with highway-env's steering law plus feed-forward.
Every parameter is drawn per driver from `DriverModel`; the same code runs on both vehicle bases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.road import LaneIndex
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.config import VehicleClass

HEAVY_MASS_LIMIT = 3.5  # [t] classes heavier than this keep out of the leftmost lane
HEAVY_MAX_SPEED = 25.0  # [m/s] speed limiter of goods vehicles over 3.5 t (90 km/h)
EMERGENCY_GAP = 0.5  # [m] bumper gap the emergency layer of car following keeps
ABORT_DURATION = 2.0  # [s] lateral move back into the lane of an aborted lane change


@dataclass(frozen=True)
class DriverModel:
    """Distributions of the per-driver parameters (uniform on [low, high] unless noted)."""

    time_headway_median: float = 0.75  # IDM T (bumper-to-bumper time gap) [s], log-normal
    time_headway_sigma: float = 0.3  # log-normal shape
    time_headway_range: tuple[float, float] = (0.5, 2.0)  # [s] clip
    jam_distance: tuple[float, float] = (1.5, 3.0)  # IDM s0, bumper to bumper [m]
    politeness: tuple[float, float] = (0.1, 0.5)  # MOBIL p
    keep_right_bias: tuple[float, float] = (0.4, 0.6)  # MOBIL a_bias [m/s2]
    lane_change_threshold: float = 0.5  # MOBIL a_th [m/s2]
    safe_braking: float = 2.0  # MOBIL b_safe: most braking a lane change may impose [m/s2]
    right_lookahead: float = 15.0  # [s] no move right onto a slower leader reached sooner than this
    lane_change_duration: tuple[float, float] = (4.0, 7.0)  # [s], whole lateral move
    lane_noise_sd: tuple[float, float] = (0.10, 0.20)  # lateral SD while keeping a lane [m]
    lane_noise_periods: tuple[tuple[float, float], tuple[float, float]] = ((6.0, 12.0), (15.0, 30.0))  # [s]
    acc_scale: tuple[float, float] = (0.85, 1.15)  # times the class's comfortable acceleration


DRIVER_MODEL = DriverModel()


def draw_driver(
    rng: np.random.Generator, vclass: VehicleClass, target_speed: float, model: DriverModel = DRIVER_MODEL
) -> dict[str, Any]:
    """One human driver's parameters, drawn with `rng` (the vehicle's own stream), under the names
    HumanDriver's attributes have; both engines take a driver from here (the array engine maps
    the names to its table's columns)."""
    lo, hi = model.time_headway_range
    heavy = is_heavy(vclass)
    params: dict[str, Any] = {"heavy": heavy, "BRAKE_MAX": vclass.brake_max}
    params["COMFORT_ACC_MAX"] = vclass.comfort_acc_max * draw(rng, model.acc_scale)
    t = model.time_headway_median * math.exp(model.time_headway_sigma * float(rng.standard_normal()))
    params["TIME_WANTED"] = min(max(t, lo), hi)
    params["JAM_DISTANCE"] = draw(rng, model.jam_distance)
    params["POLITENESS"] = draw(rng, model.politeness)
    params["KEEP_RIGHT_BIAS"] = draw(rng, model.keep_right_bias)
    params["LANE_CHANGE_MIN_ACC_GAIN"] = model.lane_change_threshold
    params["SAFE_BRAKING"] = model.safe_braking
    params["RIGHT_LOOKAHEAD"] = model.right_lookahead
    params["LANE_CHANGE_DURATION"] = draw(rng, model.lane_change_duration)
    sd = draw(rng, model.lane_noise_sd)
    # Two sinusoids of amplitude sd each: SD sqrt(sd^2/2 + sd^2/2) = sd.
    params["lane_noise"] = tuple(
        (sd, 2.0 * math.pi / draw(rng, period), float(rng.uniform(0.0, 2.0 * math.pi)))
        for period in model.lane_noise_periods
    )
    if heavy:
        params["MAX_SPEED"] = HEAVY_MAX_SPEED
        params["target_speed"] = min(target_speed, HEAVY_MAX_SPEED)
    return params


def draw(rng: np.random.Generator, value: float | tuple[float, float] | list[float]) -> float:
    """A scalar setting as is, or a uniform draw from a [low, high] pair."""
    if isinstance(value, (list, tuple)):
        return float(rng.uniform(value[0], value[1]))
    return float(value)


def min_jerk(u: float) -> tuple[float, float]:
    """Minimum-jerk ramp from 0 to 1 over u in [0, 1] and its derivative d/du."""
    if u >= 1.0:
        return 1.0, 0.0
    if u <= 0.0:
        return 0.0, 0.0
    u2 = u * u
    return u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - 2.0 * u + u2)


def is_heavy(vclass: VehicleClass) -> bool:
    """Goods vehicles over 3.5 t: no leftmost lane, speed limited."""
    return vclass.mass > HEAVY_MASS_LIMIT


def iidm(v: float, v0: float, z: float, a: float, b: float) -> float:
    """Improved IDM (Treiber & Kesting, Traffic Flow Dynamics, 2013, sec. 11.3.4), delta = 4: speed
    v, desired speed v0, z = s*/s, acceleration a, comfortable deceleration b. Unlike IDM, a
    follower keeps the gap s* (not a much larger one) behind a leader only a little slower than v0."""
    if v <= v0:
        r = v / v0
        free = a * (1.0 - r * r * r * r)
        if z >= 1.0:
            return a * (1.0 - z * z)
        if free <= 0.0 or z <= 0.0:
            return free
        return free * (1.0 - z ** (2.0 * a / free))
    free = -b * (1.0 - (v0 / v) ** (a * 4.0 / b))
    return free + a * (1.0 - z * z) if z >= 1.0 else free


class HumanDriver:
    """Longitudinal (IDM) and lateral (MOBIL, lane keeping) driving of one human driver."""

    # Defaults; `setup_driver` draws this driver's own values.
    JAM_DISTANCE = 2.0  # [m] bumper to bumper
    BRAKE_MAX = 8.0  # [m/s2] emergency braking
    KEEP_RIGHT_BIAS = 0.3  # [m/s2]
    LANE_CHANGE_DURATION = 5.0  # [s]
    SAFE_BRAKING = 2.0  # [m/s2]
    RIGHT_LOOKAHEAD = 15.0  # [s]
    heavy = False
    clock = 0.0
    lane_noise: tuple = ()  # (amplitude [m], angular frequency [rad/s], phase [rad]) per sinusoid
    _move_lane = None
    _move_start = -math.inf
    _move_from = 0.0
    _move_duration = 1.0

    def setup_driver(
        self, rng: np.random.Generator, vclass: VehicleClass, model: DriverModel = DRIVER_MODEL
    ) -> None:
        """Draw this driver's parameters (with `rng`, this vehicle's own stream): draw_driver's."""
        self.driver_rng = rng
        self.clock = 0.0
        for name, value in draw_driver(rng, vclass, self.target_speed, model).items():
            setattr(self, name, value)
        self._move_lane = self.target_lane_index
        self._move_start = -math.inf
        self._move_from = 0.0
        self._move_duration = self.LANE_CHANGE_DURATION

    def step(self, dt: float) -> None:
        self.clock += dt
        super().step(dt)

    # ----- longitudinal ------------------------------------------------------------------------

    def acceleration(
        self,
        ego_vehicle: Vehicle | None,
        front_vehicle: Vehicle | None = None,
        rear_vehicle: Vehicle | None = None,
    ) -> float:
        """IDM acceleration of `ego_vehicle` behind `front_vehicle`, with ego's own parameters when it
        is a human driver (highway-env would use the caller's)."""
        if ego_vehicle is None or not isinstance(ego_vehicle, Vehicle):
            return 0.0
        driver = ego_vehicle if isinstance(ego_vehicle, HumanDriver) else self
        return driver.idm(ego_vehicle, front_vehicle)

    def free_speed(self) -> float:
        """The desired speed v0 [m/s]."""
        return max(self.target_speed, 0.0)

    def idm(self, ego: Vehicle, front: Vehicle | None) -> float:
        """IIDM acceleration with this driver's parameters for the state of `ego` (itself, or a
        non-human follower); `front` None is a free road."""
        v = max(ego.speed, 0.0)
        v0 = self.free_speed() if ego is self else max(getattr(ego, "target_speed", v), 0.0)
        v0 = v0 if v0 > 1e-2 else 1e-2
        a = self.COMFORT_ACC_MAX
        if front is None:
            return iidm(v, v0, 0.0, a, -self.COMFORT_ACC_MIN)
        gap = ego.lane_distance_to(front) - (ego.LENGTH + front.LENGTH) / 2
        acc = iidm(v, v0, self._gap_ratio(v, front.speed, gap), a, -self.COMFORT_ACC_MIN)
        dv = v - front.speed
        if dv > 0:
            # Emergency layer: when it takes more than the comfortable deceleration b, at least the
            # constant deceleration that stops the closing before the gap shrinks to EMERGENCY_GAP,
            # behind a leader that keeps braking as it does now.
            action = getattr(front, "action", None)
            lead = action.get("acceleration", 0.0) if action else 0.0
            lead = lead if lead < 0.0 else 0.0
            room = gap - EMERGENCY_GAP
            need = lead - dv * dv / (2.0 * (room if room > 0.1 else 0.1))
            if need < self.COMFORT_ACC_MIN and need < acc:  # only when it asks for more than b
                acc = need
        return acc

    def _gap_ratio(self, v: float, v_front: float, gap: float) -> float:
        """s*/s of IDM for a bumper gap `gap` (a gap under 0.1 m counts as 0.1 m)."""
        ab = self.COMFORT_ACC_MAX * -self.COMFORT_ACC_MIN
        dynamic = v * self.TIME_WANTED + v * (v - v_front) / (2.0 * math.sqrt(ab))
        s_star = self.JAM_DISTANCE + (dynamic if dynamic > 0 else 0.0)
        return s_star / (gap if gap > 0.1 else 0.1)

    def desired_gap(
        self, ego_vehicle: Vehicle, front_vehicle: Vehicle = None, projected: bool = True
    ) -> float:
        """IDM's s* bumper to bumper, with ego's own parameters when it is a human driver."""
        driver = ego_vehicle if isinstance(ego_vehicle, HumanDriver) else self
        v = max(ego_vehicle.speed, 0.0)
        ab = driver.COMFORT_ACC_MAX * -driver.COMFORT_ACC_MIN
        dynamic = v * driver.TIME_WANTED + v * (v - front_vehicle.speed) / (2.0 * math.sqrt(ab))
        return driver.JAM_DISTANCE + max(dynamic, 0.0)

    def act(self, action: dict | str = None) -> None:
        """IDMVehicle.act with this driver's policies and an asymmetric clip (brake_max, acc_max)."""
        if self.crashed:
            return
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        limit = self.MAX_STEERING_ANGLE
        steering = min(max(self.steering_control(self.target_lane_index), -limit), limit)
        road = self.road
        front, _ = road.neighbour_vehicles(self, self.lane_index)
        acc = self.idm(self, front)
        if self.lane_index != self.target_lane_index:
            front, _ = road.neighbour_vehicles(self, self.target_lane_index)
            acc = min(acc, self.idm(self, front))
        self.action = {"steering": steering, "acceleration": min(max(acc, -self.BRAKE_MAX), self.ACC_MAX)}

    # ----- lane changes ------------------------------------------------------------------------

    def lane_allowed(self, lane_index: LaneIndex) -> bool:
        """Heavy vehicles keep out of the leftmost lane (id 0) of a multi-lane road."""
        return not (self.heavy and lane_index[2] == 0)

    def change_lane_policy(self) -> None:
        """MOBIL with keep-right bias every LANE_CHANGE_DELAY, no decision while a lane change runs;
        a lane change still in its first lane is aborted when the target lane stops being safe."""
        if self.clock - self._move_start < self._move_duration:
            if self.lane_index != self.target_lane_index and not self._target_still_safe():
                self.target_lane_index = self.lane_index
            return
        if self.lane_index != self.target_lane_index:
            return
        if not utils.do_every(self.LANE_CHANGE_DELAY, self.timer):
            return
        self.timer = 0
        if self.speed < 1:
            return
        best, best_gain = None, 0.0
        for lane_index in self.road.network.side_lanes(self.lane_index):
            if not self.lane_allowed(lane_index):
                continue
            if not self.road.network.get_lane(lane_index).is_reachable_from(self.position):
                continue
            if self._merge_conflict(lane_index):
                continue
            margin = self.mobil_margin(lane_index)
            if margin is not None and margin > 0 and (best is None or margin > best_gain):
                best, best_gain = lane_index, margin
        if best is not None:
            self.target_lane_index = best

    def _safe_in(self, lane_index: LaneIndex, braking: float) -> bool:
        """Room in `lane_index`: positive bumper gaps with our jam distance, and neither we nor the new
        follower need to brake harder than `braking`."""
        front, rear = self.road.neighbour_vehicles(self, lane_index)
        if front is not None:
            if self.lane_distance_to(front) - (self.LENGTH + front.LENGTH) / 2 < self.JAM_DISTANCE:
                return False
            if self.idm(self, front) < -braking:
                return False
        if rear is not None:
            if self.lane_distance_to(rear) * -1 - (self.LENGTH + rear.LENGTH) / 2 < self.JAM_DISTANCE:
                return False
            if self.acceleration(rear, self) < -braking:
                return False
        return True

    def mobil_gain(self, lane_index: LaneIndex) -> float | None:
        """MOBIL's incentive for a change to `lane_index` (None when the safety criterion fails)."""
        if not self._safe_in(lane_index, self.SAFE_BRAKING):
            return None
        road = self.road
        new_front, new_rear = road.neighbour_vehicles(self, lane_index)
        old_front, old_rear = road.neighbour_vehicles(self)
        gain = self.idm(self, new_front) - self.idm(self, old_front)
        if new_rear is not None:
            gain += self.POLITENESS * (
                self.acceleration(new_rear, self) - self.acceleration(new_rear, new_front)
            )
        if old_rear is not None:
            gain += self.POLITENESS * (
                self.acceleration(old_rear, old_front) - self.acceleration(old_rear, self)
            )
        return gain

    def mobil_margin(self, lane_index: LaneIndex) -> float | None:
        """MOBIL's incentive minus the keep-right threshold for `lane_index` (> 0: change), None when
        unsafe, not allowed, or a move right that would soon catch up with a slower leader."""
        if not self.lane_allowed(lane_index):
            return None
        gain = self.mobil_gain(lane_index)
        if gain is None:
            return None
        if lane_index[2] > self.lane_index[2]:
            front, _ = self.road.neighbour_vehicles(self, lane_index)
            if front is not None and front.speed < self.speed:
                gap = self.lane_distance_to(front) - (self.LENGTH + front.LENGTH) / 2
                if gap < self.RIGHT_LOOKAHEAD * (self.speed - front.speed):
                    return None  # would only have to pull out again
            return gain - self.LANE_CHANGE_MIN_ACC_GAIN + self.KEEP_RIGHT_BIAS
        return gain - self.LANE_CHANGE_MIN_ACC_GAIN - self.KEEP_RIGHT_BIAS

    def mobil(self, lane_index: LaneIndex) -> bool:
        """Whether MOBIL (keep-right, this driver's parameters) would change to `lane_index` now."""
        margin = self.mobil_margin(lane_index)
        return margin is not None and margin > 0

    def _merge_conflict(self, lane_index: LaneIndex, ahead_only: bool = False) -> bool:
        """A vehicle two lanes over heading into `lane_index` within 30 m or 2 s of us (only one
        ahead of us with `ahead_only`: then it goes first)."""
        lanes = self.road.network.graph[lane_index[0]][lane_index[1]]
        far_id = 2 * lane_index[2] - self.lane_index[2]
        if not 0 <= far_id < len(lanes):
            return False
        reach = max(30.0, 2.0 * self.speed)
        for other in self.road.neighbour_vehicles(self, (lane_index[0], lane_index[1], far_id)):
            if other is None or getattr(other, "target_lane_index", None) != lane_index:
                continue
            d = self.lane_distance_to(other)
            if abs(d) - (self.LENGTH + other.LENGTH) / 2 < reach and (d > 0 or not ahead_only):
                return True
        return False

    def _target_still_safe(self) -> bool:
        """The target lane still has room, and no vehicle ahead two lanes over is heading into it."""
        if not self._safe_in(self.target_lane_index, self.BRAKE_MAX / 2):
            return False
        return not self._merge_conflict(self.target_lane_index, ahead_only=True)

    # ----- lateral control ---------------------------------------------------------------------

    def _lane_change_duration(self) -> float:
        return self.LANE_CHANGE_DURATION

    def lateral_reference(self) -> tuple[float, float]:
        """Offset from the target lane's centre [m] that the driver steers to, and its rate [m/s]."""
        offset = rate = 0.0
        t = self.clock
        for amplitude, w, phase in self.lane_noise:
            a = w * t + phase
            offset += amplitude * math.sin(a)
            rate += amplitude * w * math.cos(a)
        u = (t - self._move_start) / self._move_duration
        if u < 1.0:
            ramp, slope = min_jerk(u)
            offset += self._move_from * (1.0 - ramp)
            rate -= self._move_from * slope / self._move_duration
        return offset, rate

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        """highway-env's ControlledVehicle.steering_control around `lateral_reference` (feed-forward)."""
        target_lane = self.road.network.get_lane(target_lane_index)
        lane_coords = target_lane.local_coordinates(self.position)
        if target_lane_index != self._move_lane:
            # A new target lane (lane change, abort, cut-in): glide from here to its centre; an
            # abort (a move cut short) swerves back quickly.
            aborted = self.clock - self._move_start < self._move_duration
            self._move_lane = target_lane_index
            self._move_start = self.clock
            self._move_duration = ABORT_DURATION if aborted else self._lane_change_duration()
            self._move_from = 0.0
            self._move_from = float(lane_coords[1]) - self.lateral_reference()[0]
        lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
        lane_future_heading = target_lane.heading_at(lane_next_coords)
        offset, offset_rate = self.lateral_reference()
        lateral_speed_command = -self.KP_LATERAL * (lane_coords[1] - offset) + offset_rate
        speed = utils.not_zero(self.speed)
        heading_command = np.arcsin(min(max(lateral_speed_command / speed, -1), 1))
        heading_ref = lane_future_heading + min(max(heading_command, -np.pi / 4), np.pi / 4)
        heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip_angle = np.arcsin(min(max(self.LENGTH / 2 / speed * heading_rate_command, -1), 1))
        steering_angle = np.arctan(2 * np.tan(slip_angle))
        return float(min(max(steering_angle, -self.MAX_STEERING_ANGLE), self.MAX_STEERING_ANGLE))
