"""Scenario defaults (vehicle classes, rogue behaviours) and the one-place validation of a config."""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from roguesim.envs.errors import ConfigError
from roguesim.predictor.conflict_criterion import DEFAULT_THRESHOLD


@dataclass(frozen=True)
class VehicleClass:
    """One class of the vehicle mix: body size, mass, IDM accelerations and desired speed."""

    name: str
    length: float  # [m]
    width: float  # [m]
    mass: float  # [t]; over 3.5 t: no leftmost lane, speed limiter (envs.drivers)
    acc_max: float  # most acceleration [m/s2] (IDMVehicle.ACC_MAX)
    comfort_acc_max: float  # IDM a [m/s2] (COMFORT_ACC_MAX), scaled per driver
    comfort_acc_min: float  # IDM comfortable deceleration -b [m/s2] (COMFORT_ACC_MIN, negative)
    brake_max: float  # emergency braking [m/s2]
    speed_fraction: tuple[float, float]  # desired speed, as a fraction of the lane speed limit


# From small cars to heavy trucks ("car" is highway-env's 5 m x 2 m vehicle). IDM's b is the
# comfortable deceleration it plans with (Treiber & Kesting use 1.5-3 m/s2); `brake_max` bounds the
# command in an emergency (dry-road full braking: cars about 8 m/s2, loaded trucks about 5-6).
VEHICLE_CLASSES: dict[str, VehicleClass] = {
    c.name: c
    for c in (
        VehicleClass("small_car", 4.0, 1.8, 1.2, 6.0, 3.0, -3.0, 8.0, (0.95, 1.20)),
        VehicleClass("car", 5.0, 2.0, 1.5, 6.0, 3.0, -3.0, 8.0, (0.95, 1.20)),
        VehicleClass("suv", 5.4, 2.1, 2.2, 6.0, 2.6, -3.0, 8.0, (0.92, 1.15)),
        VehicleClass("van", 6.0, 2.2, 3.0, 5.5, 2.0, -2.8, 7.0, (0.85, 1.05)),
        VehicleClass("truck", 10.0, 2.5, 12.0, 5.0, 1.2, -2.5, 6.0, (0.72, 0.83)),
        VehicleClass("heavy_truck", 16.0, 2.6, 40.0, 4.5, 0.8, -2.0, 5.5, (0.70, 0.80)),
    )
}

BEHAVIOURS: tuple[str, ...] = ("zigzag", "cutin", "speeding", "tailgating")
# Keys of earlier versions, and the one line a config naming them gets.
RETIRED_KEYS: dict[str, str] = {
    "engine": "the array engine (envs.array_road) is the only engine",
    "fast": "the array engine (envs.array_road) is the only engine; for stock highway-env use highway-v0",
}

# Longest vehicle plus clearance: the road length one vehicle needs in a lane at spawn time.
SLOT_LENGTH = max(c.length for c in VEHICLE_CLASSES.values()) + 2.0  # [m]
# Bounds far above any real road (the widest motorways have about 13 lanes a direction) but below
# sizes at which a reset would run for minutes or run out of memory.
MAX_LANES = 32
MAX_VEHICLES = 1_000_000
MAX_TRAFFIC_LENGTH = 1_000_000.0  # [m]


def default_rogue_config() -> dict:
    """Per-behaviour settings of rogue vehicles; a [low, high] pair is drawn per vehicle."""
    return {
        # Relative weights of the behaviours among rogue vehicles (apportioned, then shuffled).
        "behaviours": {"zigzag": 1.0, "cutin": 1.0, "speeding": 1.0, "tailgating": 1.0},
        "color": [230, 40, 200],  # RGB when rendered
        "zigzag": {
            # Lateral sinusoid inside the lane; amplitude * (2 pi / period)^2 <= 2 m/s2 at the defaults.
            "amplitude": [0.5, 0.8],  # [m]
            "period": [4.5, 7.0],  # [s]
        },
        "cutin": {
            "rate": 0.01,  # attempted cut-ins per second (Poisson process per vehicle), 36 an hour
            "min_clearance": 2.0,  # bumper-to-bumper room needed ahead and behind [m]
            "min_time_gap": 0.3,  # ... and at least this time gap at the speeds involved [s]
            "duration": [2.0, 3.0],  # lateral move [s] (normal drivers: 4-7 s)
        },
        "speeding": {
            "speed_factor": [1.3, 1.5],  # desired speed / lane speed limit (never a heavy vehicle)
            "max_speed": 60.0,  # replaces Vehicle.MAX_SPEED (40 m/s) for these vehicles [m/s]
        },
        "tailgating": {
            "time_wanted": [0.15, 0.45],  # IDM time gap T [s] (normal drivers: median 0.85 s)
            "jam_distance": 1.0,  # IDM s0, bumper to bumper [m] (normal drivers: 1.5-3 m)
            "speed_factor": [1.05, 1.2],  # desired speed / lane speed limit (never a heavy vehicle)
            # Braking it plans a late approach with, kinematically [m/s2] (normal drivers: IDM's s*).
            "approach_braking": [5.0, 6.5],
        },
    }


def default_vehicle_mix() -> dict:
    """Relative shares of the vehicle classes among normal and rogue vehicles."""
    return {"small_car": 0.15, "car": 0.40, "suv": 0.20, "van": 0.10, "truck": 0.10, "heavy_truck": 0.05}


def scenario_defaults() -> dict:
    """The scenario's own config keys and their defaults (merged over highway-env's)."""
    return {
        "lanes_count": 4,
        "normal_vehicles_count": 80,
        "rogue_vehicles_count": 20,
        "duration": 60,  # [s]
        "simulation_frequency": 20,  # [Hz]
        "policy_frequency": 20,  # [Hz]
        "ego_autopilot": False,
        "terminate_on_ego_crash": True,
        "speed_limit": 30.0,  # [m/s]
        "traffic_length": 1500.0,  # stretch of road centred on the ego that holds the traffic [m]
        "recycle_margin": 50.0,  # how far beyond that stretch a vehicle goes before it is recycled [m]
        # A wreck (not the ego) standing longer than this is towed and recycled [s]; None: never.
        # Short, so that one crash does not block a lane for the rest of an episode.
        "wreck_clear_time": 10.0,
        "vehicle_mix": default_vehicle_mix(),
        "rogue": default_rogue_config(),
        "prediction": None,  # online-prediction settings, read by envs.prediction_settings
        # Conflict warnings from the look-aheads (envs.conflict_warnings) in info["conflicts"]:
        # the bumper-to-bumper gap [m] below which a pair is in conflict; None: no warnings.
        "conflict_margin": 1.0,
        # Risk (probability of the look-ahead's modes in conflict) at which a warning is raised.
        "conflict_threshold": DEFAULT_THRESHOLD,
        # Scripted events (envs.scripted_events): [{"t": 12.0, "vehicle": 7, "action": "cut_in"}, ...].
        "events": [],
        "replay": None,  # recorded traffic to replay, read by envs.replay_config (docs/replay.md)
    }


def _fail(key: str, value: Any, why: str) -> None:
    raise ConfigError(f"config key {key!r} = {value!r}: {why}")


def _unknown(key: str, known: list[str]) -> None:
    near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    raise ConfigError(f"unknown config key {key!r}{hint}")


def _number(key: str, value: Any) -> float:
    # NumPy scalars are numbers too (a value read from an array, a sweep's np.linspace).
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        _fail(key, value, "expected a number")
    if not math.isfinite(value):  # NaN passes every comparison below; inf overflows the road
        _fail(key, value, "expected a finite number")
    return float(value)


def _range(key: str, value: Any, low: float, high: float | None = None) -> tuple[float, float]:
    """A scalar or a [low, high] pair, every value within [low, high]."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            _fail(key, value, "expected a number or a [low, high] pair")
        lo, hi = _number(key, value[0]), _number(key, value[1])
        if lo > hi:
            _fail(key, value, "low is above high")
    else:
        lo = hi = _number(key, value)
    if lo < low or (high is not None and hi > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        _fail(key, value, f"must be {bound}")
    return lo, hi


def _positive_int(key: str, value: Any, allow_zero: bool, high: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        _fail(key, value, "expected an integer")
    if value < 0 or (value == 0 and not allow_zero):
        _fail(key, value, "must be positive" if not allow_zero else "must be >= 0")
    if value > high:  # beyond it a reset would run for minutes or exhaust memory
        _fail(key, value, f"must be at most {high}")
    return int(value)


def plain(value: Any) -> Any:
    """`value` with NumPy scalars turned into Python ones, through dicts, lists and tuples (so a
    config holding np.float64 values validates, compares and writes to JSON like any other)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    return value


def merge_nested(base: dict, override: Mapping, path: str, replace: frozenset[str] = frozenset()) -> dict:
    """Deep-merge `override` into a copy of `base`, rejecting keys `base` lacks; paths in `replace` are
    taken whole from `override`."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        sub = f"{path}.{key}"
        if key not in base:
            _unknown(sub, [f"{path}.{k}" for k in base])
        if isinstance(base[key], dict) and sub not in replace:
            if not isinstance(value, Mapping):
                _fail(sub, value, "expected a mapping")
            out[key] = merge_nested(base[key], value, sub, replace)
        else:
            out[key] = copy.deepcopy(dict(value) if isinstance(value, Mapping) else value)
    return out


def check_keys(config: Mapping, known: Mapping) -> None:
    """Raise ConfigError on a top-level key `known` lacks, suggesting the nearest known name."""
    for key in config:
        if key in RETIRED_KEYS and key not in known:
            raise ConfigError(f"config key {key!r} is gone: {RETIRED_KEYS[key]}")
        if key not in known:
            _unknown(key, list(known))


def validate(config: Mapping) -> None:
    """Check the scenario keys of a full config; raise ConfigError with one line naming the key."""
    lanes, normal, rogue = _validate_counts(config)
    _validate_timing(config)
    ego_lane = config.get("initial_lane_id")
    if ego_lane is not None and (
        isinstance(ego_lane, bool) or not isinstance(ego_lane, (int, np.integer)) or not 0 <= ego_lane < lanes
    ):
        _fail("initial_lane_id", ego_lane, f"expected None or a lane id in [0, {lanes - 1}]")
    if config.get("controlled_vehicles", 1) != 1:
        _fail(
            "controlled_vehicles", config["controlled_vehicles"], "the scenario has exactly one ego vehicle"
        )
    for key in ("ego_autopilot", "terminate_on_ego_crash"):
        if not isinstance(config[key], bool):
            _fail(key, config[key], "expected true or false")
    length = _validate_road(config)
    capacity = lanes * int(length // SLOT_LENGTH)
    if normal + rogue + 1 > capacity:
        key = "rogue_vehicles_count" if rogue > capacity - 1 else "normal_vehicles_count"
        raise ConfigError(
            f"config key {key!r}: {normal} normal + {rogue} rogue vehicles + the ego do not fit on "
            f"{lanes} lanes x {length:g} m of traffic_length (at most {capacity} vehicles, "
            f"{SLOT_LENGTH:g} m each)"
        )
    _validate_mix(config["vehicle_mix"])
    _validate_rogue(config["rogue"], rogue)
    from roguesim.envs.replay_config import check_replay  # imports this module

    check_replay(config.get("replay"))


def _validate_counts(config: Mapping) -> tuple[int, int, int]:
    """Lanes, normal and rogue vehicles: (lanes, normal, rogue)."""
    lanes = _positive_int("lanes_count", config["lanes_count"], allow_zero=False, high=MAX_LANES)
    normal = _positive_int(
        "normal_vehicles_count", config["normal_vehicles_count"], allow_zero=True, high=MAX_VEHICLES
    )
    rogue = _positive_int(
        "rogue_vehicles_count", config["rogue_vehicles_count"], allow_zero=True, high=MAX_VEHICLES
    )
    if normal + rogue == 0:
        _fail("normal_vehicles_count", normal, "the scenario needs at least one vehicle besides the ego")
    return lanes, normal, rogue


def _validate_timing(config: Mapping) -> None:
    """Episode length and the two frequencies."""
    if _number("duration", config["duration"]) <= 0:
        _fail("duration", config["duration"], "must be positive")
    sim = _positive_int("simulation_frequency", config["simulation_frequency"], allow_zero=False, high=1000)
    pol = _positive_int("policy_frequency", config["policy_frequency"], allow_zero=False, high=1000)
    if sim % pol:
        _fail("policy_frequency", pol, f"must divide simulation_frequency ({sim}) exactly")


def _validate_road(config: Mapping) -> float:
    """Speed limit, the stretch of traffic, recycling, wrecks and warnings; the traffic length [m]."""
    if _number("speed_limit", config["speed_limit"]) <= 0:
        _fail("speed_limit", config["speed_limit"], "must be positive")
    length = _number("traffic_length", config["traffic_length"])
    if not 0 < length <= MAX_TRAFFIC_LENGTH:
        _fail("traffic_length", length, f"must be positive and at most {MAX_TRAFFIC_LENGTH:g} m")
    if _number("recycle_margin", config["recycle_margin"]) < 0:
        _fail("recycle_margin", config["recycle_margin"], "must be >= 0")
    if (
        config["wreck_clear_time"] is not None
        and _number("wreck_clear_time", config["wreck_clear_time"]) <= 0
    ):
        _fail("wreck_clear_time", config["wreck_clear_time"], "must be positive (or None: never)")
    margin = config["conflict_margin"]
    if margin is not None and not 0 <= _number("conflict_margin", margin) <= 10:
        _fail("conflict_margin", margin, "expected a gap in [0, 10] metres (or None: no warnings)")
    if not 0 <= _number("conflict_threshold", config["conflict_threshold"]) <= 1:
        _fail("conflict_threshold", config["conflict_threshold"], "expected a risk in [0, 1]")
    return length


def _validate_shares(key: str, shares: Any, known: Any, expected: str) -> float:
    """Check a mapping of known names to non-negative numbers; returns their sum."""
    if not isinstance(shares, Mapping):
        _fail(key, shares, f"expected a mapping of {expected}")
    for name, share in shares.items():
        if name not in known:
            _unknown(f"{key}.{name}", [f"{key}.{k}" for k in known])
        if _number(f"{key}.{name}", share) < 0:
            _fail(f"{key}.{name}", share, "must be >= 0")
    return sum(float(s) for s in shares.values())


def _validate_mix(mix: Any) -> None:
    if isinstance(mix, Mapping) and not mix:
        _fail("vehicle_mix", mix, "expected a mapping of vehicle class to share")
    if _validate_shares("vehicle_mix", mix, VEHICLE_CLASSES, "vehicle class to share") <= 0:
        _fail("vehicle_mix", dict(mix), "the shares must not all be zero")


def _validate_rogue(rogue: Any, count: int) -> None:
    if not isinstance(rogue, Mapping):
        _fail("rogue", rogue, "expected a mapping")
    weights = rogue["behaviours"]
    total = _validate_shares("rogue.behaviours", weights, BEHAVIOURS, "behaviour name to weight")
    if count and total <= 0:
        _fail(
            "rogue.behaviours",
            dict(weights),
            "the weights must not all be zero when there are rogue vehicles",
        )
    color = rogue["color"]
    if not (
        isinstance(color, (list, tuple))
        and len(color) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in color)
    ):
        _fail("rogue.color", color, "expected three integers in [0, 255]")
    z, c, s, t = rogue["zigzag"], rogue["cutin"], rogue["speeding"], rogue["tailgating"]
    _range("rogue.zigzag.amplitude", z["amplitude"], 0.0, 1.5)
    lo, _ = _range("rogue.zigzag.period", z["period"], 0.0)
    if lo <= 0:
        _fail("rogue.zigzag.period", z["period"], "must be positive")
    _range("rogue.cutin.rate", c["rate"], 0.0)
    _range("rogue.cutin.min_clearance", c["min_clearance"], 0.0)
    _range("rogue.cutin.min_time_gap", c["min_time_gap"], 0.0)
    lo, _ = _range("rogue.cutin.duration", c["duration"], 0.0)
    if lo <= 0:
        _fail("rogue.cutin.duration", c["duration"], "must be positive")
    _range("rogue.speeding.speed_factor", s["speed_factor"], 1.0)
    max_speed = _number("rogue.speeding.max_speed", s["max_speed"])
    if max_speed <= 0:
        _fail("rogue.speeding.max_speed", max_speed, "must be positive")
    lo, _ = _range("rogue.tailgating.time_wanted", t["time_wanted"], 0.0)
    if lo <= 0:
        _fail("rogue.tailgating.time_wanted", t["time_wanted"], "must be positive")
    _range("rogue.tailgating.jam_distance", t["jam_distance"], 0.0)
    _range("rogue.tailgating.speed_factor", t["speed_factor"], 0.0)
    lo, _ = _range("rogue.tailgating.approach_braking", t["approach_braking"], 0.0, 8.0)
    if lo <= 0:
        _fail("rogue.tailgating.approach_braking", t["approach_braking"], "must be positive")
