"""The drivers' model and parameters: human drivers drawn per driver, and the four rogue behaviours.

The driving itself is compiled once, in `envs.traffic_kernels` (row by row, on the traffic tables):
- the improved IDM (IIDM, Treiber & Kesting 2013) on the bumper-to-bumper gap s, with the desired
  gap s* = s0 + max(0, v T + v dv / (2 sqrt(a b))) net of both bodies; the command is clipped to
  [-brake_max, acc_max] (emergency braking above the comfortable b);
- MOBIL with the keep-right bias of European traffic rules (Kesting, Treiber, Helbing 2007): a change
  to the left needs `bias` more advantage, a change to the right `bias` less; the new follower's own
  IDM parameters judge the braking imposed; heavy classes never enter the leftmost lane;
- lane changes follow a minimum-jerk lateral path of a per-driver duration, and lane keeping a
  slowly wandering offset (two sinusoids), tracked with highway-env's steering law plus feed-forward.
Every parameter is drawn per driver from `DriverModel` (`draw_driver`), a rogue's from config["rogue"]
(`draw_behaviour`); the scalar formulas here (`iidm`, `min_jerk`) are the kernels' own, compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.config import VehicleClass
from roguesim.envs.traffic_arrays import F

HEAVY_MASS_LIMIT = 3.5  # [t] classes heavier than this keep out of the leftmost lane
HEAVY_MAX_SPEED = 25.0  # [m/s] speed limiter of goods vehicles over 3.5 t (90 km/h)
# [m/s2] added to a heavy vehicle's keep-right bias: it pulls out only to pass much slower traffic
# and goes back at once (goods vehicles keep to the right-hand lanes).
HEAVY_EXTRA_BIAS = 1.0
EMERGENCY_GAP = 0.5  # [m] bumper gap the emergency layer of car following keeps behind a moving leader
# [m] ... and behind a leader it comes to rest behind: the least jam distance, so that a driver with a
# short time gap who brakes late still stops well short of a standing vehicle.
EMERGENCY_REST_GAP = 1.5
ABORT_DURATION = 2.0  # [s] shortest lateral move back into the lane of an aborted lane change
# [m/s2] most lateral acceleration of a lateral move's path (a lane change, an abort, a cut-in): a
# move lasts at least long enough for it (move_duration); well inside tyre grip (about 8 m/s2).
LATERAL_ACC_MAX = 3.0


@dataclass(frozen=True)
class DriverModel:
    """Distributions of the per-driver parameters (uniform on [low, high] unless noted)."""

    # Preferred time headway (front to front) [s]: a shifted log-normal (shift 0.21 s, the published
    # fit; median and shape calibrated on the headway targets), clipped at its top; drivers who want
    # to go faster keep shorter headways (rank correlation with the desired speed, see headway_time_gap).
    headway_shift: float = 0.21
    headway_median: float = 1.3
    headway_sigma: float = 1.0
    headway_max: float = 1.5
    headway_speed_correlation: float = 0.8
    time_gap_min: float = 0.1  # [s] least IDM T (bumper-to-bumper time gap)
    jam_distance: tuple[float, float] = (1.5, 3.0)  # IDM s0, bumper to bumper [m]
    politeness: tuple[float, float] = (0.1, 0.5)  # MOBIL p
    keep_right_bias: tuple[float, float] = (0.4, 0.6)  # MOBIL a_bias [m/s2]
    lane_change_threshold: float = 1.8  # MOBIL a_th [m/s2] (calibrated: normal lane changes per veh-km)
    safe_braking: float = 2.0  # MOBIL b_safe: most braking a lane change may impose [m/s2]
    right_lookahead: float = 15.0  # [s] no move right onto a slower leader reached sooner than this
    lane_change_duration: tuple[float, float] = (4.0, 7.0)  # [s], whole lateral move
    lane_noise_sd: tuple[float, float] = (0.10, 0.20)  # lateral SD while keeping a lane [m]
    lane_noise_periods: tuple[tuple[float, float], tuple[float, float]] = ((6.0, 12.0), (15.0, 30.0))  # [s]
    acc_scale: tuple[float, float] = (0.85, 1.15)  # times the class's comfortable acceleration


DRIVER_MODEL = DriverModel()


def draw_driver(
    rng: np.random.Generator,
    vclass: VehicleClass,
    target_speed: float,
    speed_limit: float,
    model: DriverModel = DRIVER_MODEL,
) -> dict[str, Any]:
    """One human driver's parameters, drawn with `rng` (the vehicle's own stream), under the names
    `driver_row` maps to the table's columns."""
    heavy = is_heavy(vclass)
    params: dict[str, Any] = {"heavy": heavy, "BRAKE_MAX": vclass.brake_max}
    params["COMFORT_ACC_MAX"] = vclass.comfort_acc_max * draw(rng, model.acc_scale)
    z = float(rng.standard_normal())
    params["JAM_DISTANCE"] = draw(rng, model.jam_distance)
    v0 = min(target_speed, HEAVY_MAX_SPEED) if heavy else target_speed
    lo, hi = vclass.speed_fraction
    rank = (target_speed / speed_limit - lo) / (hi - lo) if hi > lo else 0.5
    params["TIME_WANTED"] = headway_time_gap(z, rank, params["JAM_DISTANCE"], v0, model)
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
        params["KEEP_RIGHT_BIAS"] += HEAVY_EXTRA_BIAS
        params["MAX_SPEED"] = HEAVY_MAX_SPEED
        params["target_speed"] = min(target_speed, HEAVY_MAX_SPEED)
    return params


# Leader length [m] a preferred front-to-front headway is turned into a bumper-to-bumper time gap with.
REFERENCE_LEADER_LENGTH = 5.0
_NORMAL = NormalDist()


def headway_time_gap(z: float, rank: float, jam_distance: float, v0: float, model: DriverModel) -> float:
    """IDM T [s] of a driver: its preferred time headway (front to front, the shifted log-normal of
    `model` at the standard normal `z`, pulled towards short headways by the desired speed's `rank`
    in [0, 1] within its class's range) less what the jam distance and a REFERENCE_LEADER_LENGTH
    leader take of it at the desired speed v0, at least time_gap_min.

    Shifted log-normal: "Statistical Models for Preferred Time Headway and Time Headway of Drivers
    in Steady State Car-Following" (9th Int. Conf. on Applications of Advanced Technology in
    Transportation, ASCE 2006; FHWA aerial data). Faster drivers follow closer: the same drivers
    (young, with violations) choose short freeway headways and high speeds (Evans & Wasielewski
    1983; Wasielewski 1984)."""
    rho = model.headway_speed_correlation
    q = min(max(rank, 1e-3), 1.0 - 1e-3)
    mixed = -rho * _NORMAL.inv_cdf(q) + math.sqrt(1.0 - rho * rho) * z
    scale = model.headway_median - model.headway_shift
    preferred = min(model.headway_shift + scale * math.exp(model.headway_sigma * mixed), model.headway_max)
    gap = preferred - (jam_distance + REFERENCE_LEADER_LENGTH) / max(v0, 1.0)
    return gap if gap > model.time_gap_min else model.time_gap_min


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


def rate_ramp(u: float) -> tuple[float, float]:
    """The quintic that leaves 0 at unit slope and comes to rest at 0 over u in [0, 1] (zero
    curvature at both ends; min_jerk's companion for a move that starts moving) and its d/du."""
    if u >= 1.0 or u <= 0.0:
        return 0.0, (1.0 if u == 0.0 else 0.0)
    u2 = u * u
    return u * (
        1.0 - 6.0 * u2 + 8.0 * u2 * u - 3.0 * u2 * u2
    ), 1.0 - 18.0 * u2 + 32.0 * u2 * u - 15.0 * u2 * u2


# Peaks of |d2/du2| of min_jerk (10 / sqrt 3, at u = (3 - sqrt 3) / 6) and of rate_ramp (at the root
# u = (16 - sqrt 76) / 30 of its third derivative).
_U_RATE_PEAK = (16.0 - math.sqrt(76.0)) / 30.0
MIN_JERK_PEAK = 10.0 / math.sqrt(3.0)
RATE_RAMP_PEAK = abs(-36.0 * _U_RATE_PEAK + 96.0 * _U_RATE_PEAK**2 - 60.0 * _U_RATE_PEAK**3)


def move_duration(wanted: float, offset: float, rate: float) -> float:
    """A lateral move's duration [s]: `wanted`, or longer where its path from `offset` [m] at `rate`
    [m/s] to rest at 0 would peak above LATERAL_ACC_MAX (the smallest T with
    MIN_JERK_PEAK |offset| / T^2 + RATE_RAMP_PEAK |rate| / T <= LATERAL_ACC_MAX)."""
    d, v = abs(offset) * MIN_JERK_PEAK, abs(rate) * RATE_RAMP_PEAK
    need = (v + math.sqrt(v * v + 4.0 * LATERAL_ACC_MAX * d)) / (2.0 * LATERAL_ACC_MAX)
    return need if need > wanted else wanted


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


ACC_COOLNESS = 0.99  # c of the ACC model: how much the constant-acceleration heuristic tempers IIDM


def cah(v: float, v_lead: float, a_lead: float, gap: float, a: float) -> float:
    """The constant-acceleration heuristic (Kesting, Treiber & Helbing 2010): the acceleration that
    is just safe if the leader keeps its acceleration a_lead (capped at a) and neither reacts; speed
    v, leader speed v_lead, bumper gap `gap`."""
    al = a_lead if a_lead < a else a
    den = v_lead * v_lead - 2.0 * gap * al
    if v_lead * (v - v_lead) <= -2.0 * gap * al and den > 1e-9:  # the leader stops first
        return v * v * al / den
    dv = v - v_lead
    return al - (dv * dv / (2.0 * gap) if dv > 0.0 else 0.0)


def acc_model(a_iidm: float, a_cah: float, b: float) -> float:
    """The ACC model (Treiber & Kesting, Traffic Flow Dynamics, 2013, sec. 11.3.7): IIDM, tempered
    towards the heuristic when IIDM brakes harder (a cut-in at a short gap but no closing speed
    needs no emergency braking); b is the comfortable deceleration."""
    if a_iidm >= a_cah:
        return a_iidm
    return (1.0 - ACC_COOLNESS) * a_iidm + ACC_COOLNESS * (a_cah + b * math.tanh((a_iidm - a_cah) / b))


def emergency_deceleration(v: float, v_lead: float, b_lead: float, room: float) -> float:
    """The least constant deceleration [m/s2] (>= 0) that keeps a follower at speed v at least `room`
    metres of its gap short of a leader at v_lead that brakes at b_lead (>= 0) until it stops.

    Kinematics of two constant decelerations: when the speeds meet before the leader stops, the gap
    is least then (b_lead + dv^2 / (2 room)); otherwise it is least when the follower stops, behind
    the leader's stopping point (v^2 / (2 (room + v_lead^2 / (2 b_lead)))). A leader that will stop
    well ahead asks for little braking, not for its own deceleration. When the follower comes to
    rest (behind a standing leader or one that stops first), it keeps EMERGENCY_REST_GAP rather than
    EMERGENCY_GAP: `room` less their difference (at least 0.1 m)."""
    dv = v - v_lead
    if dv <= 0.0:
        return 0.0
    if v_lead > 0.0 and (b_lead <= 0.0 or 2.0 * room * b_lead < dv * v_lead):  # speeds meet, moving
        return b_lead + dv * dv / (2.0 * room)
    rest = room - (EMERGENCY_REST_GAP - EMERGENCY_GAP)
    rest = rest if rest > 0.1 else 0.1
    return v * v / (2.0 * (rest + (v_lead * v_lead / (2.0 * b_lead) if v_lead > 0.0 else 0.0)))


SPEEDING_TIME_GAP = 0.4  # [s] IDM T of a speeder
SPEEDING_LANE_CHANGE = 2.5  # [s] a speeder's lateral move (move_duration keeps it within LATERAL_ACC_MAX)
# [m/s2] hardest braking a cut-in may ask of its new follower at the start (firm, not an emergency:
# the gap is one MOBIL refuses, whose safe braking is 2 m/s2).
CUTIN_FOLLOWER_BRAKING = 3.0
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
    driver's (drivers.draw_driver), under the names `driver_row` maps to the table's
    columns. `comfort_acc_max` is the driver's drawn IDM a."""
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
        # Weaves: passes briskly on either side, into tighter gaps (it follows close), in short lane
        # changes, and looks for a gap four times a second.
        return {
            "target_speed": draw(rng, s["speed_factor"]) * speed_limit,
            "MAX_SPEED": float(s["max_speed"]),
            "COMFORT_ACC_MAX": comfort_acc_max * 1.5,
            "TIME_WANTED": SPEEDING_TIME_GAP,
            "POLITENESS": 0.0,
            "KEEP_RIGHT_BIAS": 0.0,
            "LANE_CHANGE_MIN_ACC_GAIN": 0.1,
            "SAFE_BRAKING": 3.0,
            "LANE_CHANGE_DELAY": 0.25,
            "LANE_CHANGE_DURATION": SPEEDING_LANE_CHANGE,
            "RIGHT_LOOKAHEAD": 0.0,
        }
    if kind == "tailgating":
        s = settings["tailgating"]
        return {
            "TIME_WANTED": draw(rng, s["time_wanted"]),
            "JAM_DISTANCE": draw(rng, s["jam_distance"]),
            "target_speed": draw(rng, s["speed_factor"]) * speed_limit,
            "LANE_CHANGE_MIN_ACC_GAIN": 3.0,  # rather sits on a bumper than passes (normal: 1.5)
            "late_braking": draw(rng, s["approach_braking"]),
        }
    return {}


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
    """The float columns of one new driver: its parameters (draw_driver, then draw_behaviour for a
    rogue, on `rng`), under the table's column names."""
    p = draw_driver(rng, vclass, target_speed, speed_limit, model)
    if kind != "normal":
        p.update(
            draw_behaviour(rng, kind, rogue, speed_limit, lane_width, vclass.width, p["COMFORT_ACC_MAX"])
        )
    row = {
        F.BRAKE_MAX: p["BRAKE_MAX"],
        F.ACC_MAX: vclass.acc_max,
        F.B: -vclass.comfort_acc_min,
        F.V0: p.get("target_speed", target_speed),
        F.VMAX: p.get("MAX_SPEED", Vehicle.MAX_SPEED),
        F.LC_DELAY: p.get("LANE_CHANGE_DELAY", IDMVehicle.LANE_CHANGE_DELAY),
        F.LATE_B: p.get("late_braking", 0.0),
    }
    row.update({col: p[name] for name, col in _DRIVER_COLUMNS.items()})
    row.update({col: p.get(name, 0.0) for name, col in _CUTIN_COLUMNS.items()})
    # Lateral sinusoids: the lane-keeping wander, or a zig-zag's single one (w = 2 pi / period, as
    # ZigZagBehaviour computes it).
    if kind == "zigzag":
        waves = ((p["zigzag_amplitude"], 2.0 * math.pi / p["zigzag_period"], p["zigzag_phase"]),)
    else:
        waves = p["lane_noise"]
    for k, cols in enumerate(((F.N1_AMP, F.N1_W, F.N1_PH), (F.N2_AMP, F.N2_W, F.N2_PH))):
        row.update(zip(cols, waves[k] if k < len(waves) else (0.0, 0.0, 0.0)))
    return row


# Driver parameters (drivers.draw_driver's names) and the columns that hold them.
_DRIVER_COLUMNS = {
    "COMFORT_ACC_MAX": F.A,
    "TIME_WANTED": F.T,
    "JAM_DISTANCE": F.S0,
    "POLITENESS": F.POLITE,
    "KEEP_RIGHT_BIAS": F.BIAS,
    "LANE_CHANGE_MIN_ACC_GAIN": F.ATH,
    "SAFE_BRAKING": F.SAFE_B,
    "RIGHT_LOOKAHEAD": F.RIGHT_LOOK,
    "LANE_CHANGE_DURATION": F.LC_DUR,
}
_CUTIN_COLUMNS = {
    "cutin_rate": F.CUT_RATE,
    "cutin_clearance": F.CUT_CLEAR,
    "cutin_time_gap": F.CUT_TGAP,
    "cutin_duration": F.CUT_DUR,
    "next_cutin": F.CUT_NEXT,
}
