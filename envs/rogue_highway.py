"""The rogue-traffic highway scenario: a HighwayEnv with a vehicle mix, rogue drivers and recycling."""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from highway_env.envs.common.action import Action
from highway_env.envs.common.observation import KinematicObservation
from highway_env.envs.highway_env import HighwayEnv
from highway_env.vehicle.controller import MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim.envs.array_road import ArrayRoad
from roguesim.envs.blas_threads import single_blas_thread
from roguesim.envs.config import (
    SLOT_LENGTH,
    VEHICLE_CLASSES,
    VehicleClass,
    check_keys,
    merge_nested,
    plain,
    scenario_defaults,
    validate,
)
from roguesim.envs.conflict_warnings import as_records, conflict_warnings, no_warnings, road_bodies
from roguesim.envs.crash_records import traffic_crash_records
from roguesim.envs.drivers import HEAVY_MAX_SPEED, driver_row, is_heavy
from roguesim.envs.errors import ConfigError
from roguesim.envs.fast_observation import FastKinematicObservation
from roguesim.envs.lanes import fast_straight_road_network
from roguesim.envs.overlay import enable_offscreen, quiet_headless_sdl, render_rgb_array
from roguesim.envs.placement import (
    LIGHT_ONLY,
    START_HEADWAY,
    START_LEAST_ACC,
    START_SLOT_SPARE,
    apportion,
    capped_start_speeds,
    class_cdf,
    heavy_lanes_from,
    heavy_right_swaps,
    lane_counts,
    spawn_spot,
    start_lane_weights,
)
from roguesim.envs.prediction_settings import default_prediction_config
from roguesim.envs.predictor_setup import ONLINE_PREDICTORS, LivePredictor, configured_predictor
from roguesim.envs.replay import Replay, ReplayRoad, replay_for, replay_network
from roguesim.envs.scripted_events import EventScript, parse_events
from roguesim.envs.traffic_arrays import F, I, RoadGeometry
from roguesim.envs.traffic_kernels import settle_entry_speed, settle_start_speeds

# Keys of HighwayEnv's config this scenario replaces with its own (see scenario_defaults).
_DROPPED_KEYS = ("vehicles_count", "ego_spacing", "vehicles_density", "other_vehicles_type")
# Nested dicts an override replaces as a whole rather than merging key by key.
_REPLACED = frozenset({"rogue.behaviours"})


def merged_config(current: Mapping, config: Mapping | None) -> dict:
    """`config` merged over `current` as `configure` merges it (nested "rogue" key by key), validated;
    ConfigError naming the key when refused (`current` is never changed)."""
    merged = copy.deepcopy(dict(current))
    if config:
        check_keys(config, current)
        overrides = plain(dict(config))
        if isinstance(overrides.get("rogue"), Mapping):
            overrides["rogue"] = merge_nested(current["rogue"], overrides["rogue"], "rogue", _REPLACED)
        if isinstance(overrides.get("vehicle_mix"), Mapping):
            overrides["vehicle_mix"] = dict(overrides["vehicle_mix"])
        merged.update(overrides)
    check_config(merged)
    return merged


def check_config(config: Mapping) -> None:
    """ConfigError naming the key unless `config` (a whole config) is valid."""
    validate(config)
    parse_events(config["events"])


def _apply_class(vehicle: Vehicle, vclass: VehicleClass) -> None:
    """Give a highway-env vehicle a class's body size and IDM accelerations (instance attributes)."""
    vehicle.LENGTH = vclass.length
    vehicle.WIDTH = vclass.width
    vehicle.diagonal = np.sqrt(vehicle.LENGTH**2 + vehicle.WIDTH**2)  # as RoadObject.__init__ does
    vehicle.ACC_MAX = vclass.acc_max
    vehicle.COMFORT_ACC_MAX = vclass.comfort_acc_max
    vehicle.COMFORT_ACC_MIN = vclass.comfort_acc_min
    vehicle.MIN_SPEED = 0.0  # no reversing on a highway


def _label(vehicle: Vehicle, vehicle_id: int, behaviour: str, is_rogue: bool, vehicle_class: str) -> None:
    """Attach the scenario's per-vehicle labels."""
    vehicle.vehicle_id = vehicle_id
    vehicle.vehicle_class = vehicle_class
    vehicle.is_rogue = is_rogue
    vehicle.behaviour = behaviour


class RogueHighwayEnv(HighwayEnv):
    """A straight multi-lane highway with normal IDM/MOBIL traffic and rogue drivers around the ego.

    Normal vehicles are highway-env's IDMVehicle; rogue vehicles add one behaviour each (zig-zag,
    cut-in, speeding, tailgating). Vehicles drawn from a mix of classes (small cars to heavy trucks).
    Traffic lives on a stretch of `traffic_length` metres centred on the ego; a vehicle that drifts
    more than `recycle_margin` beyond it is replaced by a fresh one (new vehicle_id) at the other end.
    """

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        # AbstractEnv.__init__ calls reset(), so everything reset() reads must exist before it.
        self.online_predictor: LivePredictor | None = None
        # This step's conflict warnings as arrays (info["conflicts"] holds them as records).
        self.conflicts: dict = no_warnings()
        self.collisions: list[dict] = []
        self._step_collisions: list[dict] = []
        self._crash_times: dict[int, float] = {}  # vehicle_id -> time of its crash, vehicles on the road
        self._next_vehicle_id = 1
        self._events = EventScript(())
        self.replay: Replay | None = None  # config["replay"]: recorded traffic (envs/replay.py)
        super().__init__(config, render_mode)

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in _DROPPED_KEYS:
            config.pop(key, None)
        config.update(scenario_defaults())
        config["prediction"] = default_prediction_config()  # read by envs/prediction_settings.py
        return config

    def configure(self, config: dict | None) -> None:
        """Merge `config` over the current config (nested "rogue" key by key) and validate the result;
        a refused config (ConfigError) leaves the current one as it was."""
        merged = merged_config(self.config, config)
        previous = copy.deepcopy(self.config)
        self.config.clear()  # in place: whoever holds env.config sees the new one
        self.config.update(merged)
        super().configure(None)  # the rest of highway-env's configure (offscreen_rendering's default)
        try:
            self.replay = replay_for(self.config, self.replay, self.sim_dt)  # a bad recording is refused here
        except ConfigError:
            self.config.clear()
            self.config.update(previous)
            raise

    # ----- scene ---------------------------------------------------------------------------------

    @property
    def sim_dt(self) -> float:
        """Seconds per simulation tick."""
        return 1.0 / self.config["simulation_frequency"]

    def _road_length(self) -> float:
        """Long enough for the ego and the traffic around it for the whole episode (at up to 50 m/s)."""
        cfg = self.config
        return max(
            10000.0, self._ego_x0() + cfg["traffic_length"] + cfg["recycle_margin"] + 50.0 * cfg["duration"]
        )

    def _ego_x0(self) -> float:
        return self.config["traffic_length"] / 2 + self.config["recycle_margin"] + 50.0

    def _create_road(self) -> None:
        """A straight road of `lanes_count` lanes at `speed_limit`, its traffic on arrays."""
        if self.replay is not None:  # the recording's road
            network = replay_network(self.replay.rec, self.config["speed_limit"])
            geometry, extra = self.replay.geometry(), {"replay": self.replay}
        else:
            network = fast_straight_road_network(
                self.config["lanes_count"], length=self._road_length(), speed_limit=self.config["speed_limit"]
            )
            geometry, extra = RoadGeometry(self.config["lanes_count"]), {}
        self.road = (ReplayRoad if self.replay is not None else ArrayRoad)(
            network=network,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            geometry=geometry,
            rogue_color=tuple(self.config["rogue"]["color"]),
            **extra,
        )
        self.road.new_vehicle_id = self._new_vehicle_id  # user-added highway-env vehicles too

    def define_spaces(self) -> None:
        """AbstractEnv.define_spaces; the fast scenario observes Kinematics without pandas."""
        if "Grayscale" in str(self.config["observation"].get("type", "")):
            quiet_headless_sdl()  # its off-screen viewer opens at once: no SDL probe for a display
        try:
            super().define_spaces()
        except (ValueError, TypeError) as exc:
            # highway-env's factories refuse an unknown type or option with a bare ValueError
            # ("Unknown observation type") or TypeError (unexpected keyword): name the key.
            key = "action" if "action" in str(exc).lower() else "observation"
            raise ConfigError(f"config key {key!r} = {self.config[key]!r}: {exc}") from None
        viewer = getattr(self.observation_type, "viewer", None)  # type: ignore[has-type]  # Grayscale's
        if viewer is not None:
            enable_offscreen(viewer)  # else black frames under the dummy driver
        if type(self.observation_type) is KinematicObservation:  # type: ignore[has-type]
            self.observation_type = FastKinematicObservation(self, **self.config["observation"])

    def _create_vehicles(self) -> None:
        """Place the ego and the traffic on regular per-lane slots (jittered) around the ego."""
        cfg, rng = self.config, self.np_random
        self.collisions, self._step_collisions, self._crash_times = [], [], {}
        self._next_vehicle_id = 1
        if self.replay is not None:
            return self.replay.place(self)
        lanes = cfg["lanes_count"]
        n_other = cfg["normal_vehicles_count"] + cfg["rogue_vehicles_count"]
        length = cfg["traffic_length"]
        x_start = self._ego_x0() - length / 2
        ego_lane = cfg["initial_lane_id"] if cfg["initial_lane_id"] is not None else int(rng.integers(lanes))
        # Regular slots, a quarter more than needed (fewer if the stretch is full); the ego takes the
        # middle slot of its lane, at the centre of the stretch. Keep right from the start: each
        # lane holds a share growing to the right (as MOBIL's bias settles), its slots drawn at random.
        need, room = math.ceil((n_other + 1) / lanes), int(length // SLOT_LENGTH)
        per_lane = max(need, min(math.ceil(START_SLOT_SPARE * need), room))
        if per_lane % 2 == 0:  # odd: the ego's middle slot is the centre of the stretch
            per_lane += 1 if per_lane < room else (-1 if per_lane > need else 0)
        spacing = length / per_lane
        slots_xy = [(k, x_start + (i + 0.5) * spacing) for k in range(lanes) for i in range(per_lane)]
        ego_slot = ego_lane * per_lane + per_lane // 2
        capacity = np.full(lanes, per_lane) - (np.arange(lanes) == ego_lane)
        counts = lane_counts(start_lane_weights(lanes), n_other, capacity)
        slots = []
        for k in range(lanes):
            free = [j for j in range(k * per_lane, (k + 1) * per_lane) if j != ego_slot]
            slots += rng.choice(free, size=int(counts[k]), replace=False).tolist()
        slots.sort()
        kinds = ["normal"] * cfg["normal_vehicles_count"] + apportion(
            cfg["rogue"]["behaviours"], cfg["rogue_vehicles_count"]
        )
        kinds = [kinds[i] for i in rng.permutation(len(kinds))]

        lane_id, x = slots_xy[ego_slot]
        self.controlled_vehicles = [self._make_ego(lane_id, x)]
        self.road.vehicles = list(self.controlled_vehicles)
        self._setup_ego_row(lane_id, x)
        placed: list[list[Any]] = []  # x, lane, behaviour, class
        for slot, kind in zip(slots, kinds):
            lane_id, x = slots_xy[slot]
            # Jitter keeps neighbouring centres at least 1.5 slots apart.
            jitter = (spacing - SLOT_LENGTH) / 4
            x = x + rng.uniform(-jitter, jitter) if jitter > 0 else x
            placed.append([x, lane_id, kind, self._draw_class(heavy=kind not in LIGHT_ONLY)])
        placed.sort(key=lambda p: p[0])
        self._keep_heavy_right(placed)
        for x, lane_id, kind, vclass in placed:
            target = self._draw_target_speed(vclass)
            speed = min(target, cfg["speed_limit"]) * rng.uniform(0.85, 1.0)
            self._make_vehicle(kind, vclass, lane_id, x, speed, target)
        self._cap_start_speeds()

    def _keep_heavy_right(self, placed: list[list]) -> None:
        """Swap every heavy vehicle placed left of heavy_lanes_from with the nearest light,
        non-speeding vehicle in those lanes (the class mix is kept)."""
        first = heavy_lanes_from(self.config["lanes_count"])
        if first == 0 or not placed:
            return
        x = np.array([entry[0] for entry in placed], dtype=float)
        right = np.array([entry[1] >= first for entry in placed])
        heavy = np.array([is_heavy(VEHICLE_CLASSES[entry[3]]) for entry in placed])
        light_kind = np.array([entry[2] not in LIGHT_ONLY for entry in placed])
        for m, other in heavy_right_swaps(x, heavy & ~right, right & light_kind & ~heavy):
            placed[m][3], placed[other][3] = placed[other][3], placed[m][3]

    def _cap_start_speeds(self) -> None:
        """Slow every vehicle down to a front-to-front time headway of at least START_HEADWAY to its
        leader in the same lane (capped_start_speeds), then until none would brake harder than
        START_LEAST_ACC at its first decision (settle_start_speeds: closing speeds)."""
        t = self.road.traffic
        rows = t.alive_rows()
        f = t.f
        f[rows, F.SPEED] = capped_start_speeds(
            f[rows, F.X], t.i[rows, I.LANE], f[rows, F.LENGTH], f[rows, F.SPEED]
        )
        geometry = self.road.geometry
        settle_start_speeds(f, t.i, geometry.lanes, geometry.lane_width, START_LEAST_ACC)
        if self.road.ego_external:
            self.vehicle.speed = float(f[0, F.SPEED])
        else:
            self.road.sync_ego()

    def _draw_class(self, heavy: bool = True) -> str:
        names, cdf = class_cdf(tuple(self.config["vehicle_mix"].items()), heavy)
        if not names:  # a mix of heavy classes only: a speeder becomes a car
            return "car"
        # Generator.choice(p=...) exactly (one uniform, searched in the normalised cumulative sum),
        # without rebuilding and checking p for every vehicle.
        return names[int(np.searchsorted(cdf, self.np_random.random(), side="right"))]

    def _draw_target_speed(self, vclass: str) -> float:
        lo, hi = VEHICLE_CLASSES[vclass].speed_fraction
        target = float(self.np_random.uniform(lo, hi)) * self.config["speed_limit"]
        return min(target, HEAVY_MAX_SPEED) if is_heavy(VEHICLE_CLASSES[vclass]) else target

    def _driver_rng(self) -> np.random.Generator:
        """A fresh RNG stream for one vehicle's driver and behaviour parameters."""
        # np.random.default_rng(seed), without its argument dispatch: the same stream.
        return np.random.Generator(np.random.PCG64(int(self.np_random.integers(2**63))))

    def _make_ego(self, lane_id: int, x: float) -> Vehicle:
        lane = self.road.network.get_lane(("0", "1", lane_id))
        if self.config["ego_autopilot"]:
            # Driven by the kernels like any other car; this object only mirrors row 0. An MDPVehicle
            # because highway-env's TimeToCollision observation reads the ego's speed grid.
            speeds = self.config["action"].get("target_speeds")
            ego = MDPVehicle(self.road, lane.position(x, 0), lane.heading_at(x), 25.0, target_speeds=speeds)
            _apply_class(ego, VEHICLE_CLASSES["car"])
        else:
            ego = self.action_type.vehicle_class(self.road, lane.position(x, 0), lane.heading_at(x), 25.0)
        _label(ego, 0, "ego", False, "car")
        return ego

    def _setup_ego_row(self, lane_id: int, x: float) -> None:
        """Row 0 of the tables: the autopilot ego's driver, or a mirror of the highway-env ego."""
        ego = self.vehicle
        if self.config["ego_autopilot"]:
            target = self._draw_target_speed("car")
            params = self._driver_params("normal", "car", target, self._driver_rng())
            self.road.add_vehicle(0, "normal", "car", lane_id, x, float(ego.speed), params, row=0)
            self.road.set_ego_row(ego, external=False)
            self.road.sync_ego()
        else:
            self.road.set_ego_row(ego, external=True)

    def _new_vehicle_id(self) -> int:
        """A vehicle_id no vehicle of this episode had."""
        vid = self._next_vehicle_id
        self._next_vehicle_id += 1
        return vid

    def _driver_params(self, kind: str, vclass: str, target: float, rng: np.random.Generator) -> dict:
        cfg = self.config
        return driver_row(
            rng,
            VEHICLE_CLASSES[vclass],
            kind,
            target,
            cfg["rogue"],
            cfg["speed_limit"],
            self.road.geometry.lane_width,
        )

    def _make_vehicle(
        self,
        kind: str,
        vclass: str,
        lane_id: int,
        x: float,
        speed: float,
        target: float,
        row: int | None = None,
    ) -> int:
        """A new vehicle with a fresh vehicle_id written into a row (returned); its driver's and rogue
        parameters drawn from its own RNG stream."""
        vid = self._new_vehicle_id()
        rng = self._driver_rng()
        params = self._driver_params(kind, vclass, target, rng)
        return self.road.add_vehicle(vid, kind, vclass, lane_id, x, speed, params, rng=rng, row=row)

    # ----- simulation ------------------------------------------------------------------------------

    def _simulate(self, action: Action | None = None) -> None:
        """AbstractEnv._simulate, plus crash bookkeeping and recycling after every tick."""
        frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        self._step_collisions = []
        del self.road.rogue_events[:]
        for frame in range(frames):
            if (
                action is not None
                and not self.config["manual_control"]
                and not self.config["ego_autopilot"]
                and self.steps % frames == 0
            ):
                self.action_type.act(action)
            traffic = self.road.traffic
            self._events.apply(traffic.f, traffic.i, self.steps * self.sim_dt, self.sim_dt)
            # Recycling first: a vehicle entering the road is in this tick's collision check.
            self._recycle()
            self.road.act()
            self.road.step(self.sim_dt)
            self.steps += 1
            self._record_collisions()
            if frame < frames - 1:
                self._automatic_rendering()
        self.enable_auto_render = False

    def _record_collisions(self) -> None:
        """Append a record for every vehicle whose crashed flag went up during the last tick."""
        records = traffic_crash_records(self.road.traffic, self._crash_times, self.steps * self.sim_dt)
        self.collisions += records
        self._step_collisions += records

    def _recycle(self) -> None:
        """Every 0.25 s: replace vehicles beyond the traffic stretch, and wrecks due for clearing, by
        new ones entering at its other end; a recycled vehicle takes the row of the one it replaces.

        Without clearing, wrecks inside the traffic stretch stay forever: once they block every lane
        ahead of the ego, the ego stops and nothing ever leaves the stretch again (gridlock).
        """
        every = max(1, self.config["simulation_frequency"] // 4)
        if self.steps % every:
            return
        if self.replay is not None:
            return self.replay.recycle(self)
        cfg, road = self.config, self.road
        t = road.traffic
        ego_x = float(t.f[0, F.X])
        limit = cfg["traffic_length"] / 2 + cfg["recycle_margin"]
        rows = t.alive_rows()
        rows = rows[(rows != 0) & (t.i[rows, I.EXTERNAL] == 0)]  # highway-env vehicles are their owners'
        leaving = rows[np.abs(t.f[rows, F.X] - ego_x) > limit].tolist()
        leaving += [
            int(r)
            for r in rows[t.i[rows, I.CRASHED] == 1]
            if r not in leaving and self._wreck_due(int(t.i[r, I.VID]))
        ]
        if not leaving:
            return
        _, table = road.rows_table()
        for row in leaving:
            (vclass,), (kind,) = t.labels(np.array([row]))
            entry = self._entry(table, float(t.f[row, F.X]), ego_x, float(t.f[row, F.LENGTH]), vclass)
            if entry is None:
                continue  # no room at the entry now: try again later
            old_vid = int(t.i[row, I.VID])
            road.remove_row(row)
            self._make_vehicle(kind, vclass, *entry, row=row)
            # No faster follower has to brake hard for it (at worst it enters at that follower's speed).
            settle_entry_speed(t.f, t.i, road.geometry.lanes, road.geometry.lane_width, row, START_LEAST_ACC)
            self._crash_times.pop(old_vid, None)
            _, table = road.rows_table()

    def _wreck_due(self, vehicle_id: int) -> bool:
        """Whether the wreck `vehicle_id` has stood longer than `wreck_clear_time` (None: never)."""
        clear_after = self.config["wreck_clear_time"]
        now = self.steps * self.sim_dt
        return clear_after is not None and now - self._crash_times.get(vehicle_id, now) > clear_after

    def _entry(
        self, table: np.ndarray, old_x: float, ego_x: float, length: float, vclass: str
    ) -> tuple[int, float, float, float] | None:
        """(lane, x, speed, desired speed) of a vehicle of `vclass` replacing one that left at `old_x`:
        at the other end of the stretch, as fast as its neighbours and its room allow; None when
        there is no room there now."""
        half = self.config["traffic_length"] / 2
        edge = ego_x + (half if old_x < ego_x else -half)
        c = VEHICLE_CLASSES[vclass]
        geometry = self.road.geometry
        # The entering body may start anywhere across its lane (it starts on its wander's path): the
        # clearance is kept to the whole lane's width.
        width = geometry.lane_width
        spot = spawn_spot(table, edge, length, width, is_heavy(c), geometry.lanes, geometry.lane_width)
        if spot is None:
            return None
        lane_id, speed, room_ahead, x = spot
        target = self._draw_target_speed(vclass)
        speed = target if speed is None else min(speed, target)
        return lane_id, x, min(speed, room_ahead / START_HEADWAY), target  # front-to-front room

    # ----- gym API -----------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """gymnasium's reset; `options["config"]` is merged first, and the whole config is validated
        before anything changes (also after direct edits of `env.unwrapped.config`)."""
        if options and "config" in options:
            self.configure(options["config"])
            options = {k: v for k, v in options.items() if k != "config"}
        else:
            check_keys(self.config, self.default_config())
            check_config(self.config)
        self._events = EventScript(parse_events(self.config["events"]))
        self.replay = replay_for(self.config, self.replay, self.sim_dt)
        obs, info = super().reset(seed=seed, options=options)
        # Built from config["prediction"] (a hand-set predictor is kept); sees the first positions.
        self.online_predictor = configured_predictor(self)
        self.conflicts = no_warnings()
        if self.online_predictor is not None:
            self.online_predictor.reset(self)
            info.update(self.online_predictor.info())
            if self.config["conflict_margin"] is not None and isinstance(
                self.online_predictor, ONLINE_PREDICTORS
            ):
                info["conflicts"] = []  # no look-ahead is ready yet
        return obs, info

    def step(self, action: Action) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = super().step(action)
        self._predict(info)
        return obs, reward, terminated, truncated, info

    def advance(self, action: Action | None = None) -> tuple[bool, bool, dict]:
        """`step` without the observation and the reward: (terminated, truncated, info), info with the
        traffic's keys (time, collisions, crashes, rogue_crashes, cut_ins, and the predictor's).

        For logging the traffic itself (`roguesim generate`), where the ego's observation is unused;
        the simulation advances exactly as `step` would advance it."""
        if self.road is None or self.vehicle is None:
            raise RuntimeError("RogueHighwayEnv.advance() before reset(): call reset() first")
        self.time += 1 / self.config["policy_frequency"]
        self._simulate(action)
        info = self._traffic_info()
        self._predict(info)
        return self._is_terminated(), self._is_truncated(), info

    def _predict(self, info: dict) -> None:
        """Update the online predictor (and the conflict warnings) after a step; report them in `info`."""
        op = self.online_predictor
        if op is None:
            return
        with single_blas_thread():
            # Warnings need the look-ahead's arrays, so only the online predictor's; a hand-set
            # predictor of another class is only asked to update and report.
            op.update(self)
            info.update(op.info())
            margin = self.config["conflict_margin"]
            if margin is not None and isinstance(op, ONLINE_PREDICTORS):
                p = op.current
                self.conflicts = conflict_warnings(
                    road_bodies(self), p.ids, p.ready, p.positions, p.offsets, margin,
                    p.modes, p.mode_probs, self.config["conflict_threshold"],
                )  # fmt: skip
                info["conflicts"] = as_records(self.conflicts)

    def _info(self, obs: Any, action: Action | None = None) -> dict:
        info = super()._info(obs, action)
        info.update(self._traffic_info())
        return info

    def _traffic_info(self) -> dict:
        """The scenario's own info keys."""
        info: dict[str, Any] = {"time": float(self.time)}
        info["collisions"] = list(self._step_collisions)
        info["crashes"] = len(self.collisions)
        info["rogue_crashes"] = sum(1 for r in self.collisions if r["is_rogue"])
        info["cut_ins"] = list(self.road.rogue_events) if self.road is not None else []
        if self.config["events"]:
            info["scripted_events"], self._events.reported = self._events.reported, []
        if self.replay is not None:
            info["replay"] = self.replay.info()
        return info

    def render(self) -> np.ndarray | None:
        """highway-env's render; rgb_array frames carry the rogue vehicles' live look-aheads."""
        if self.render_mode == "rgb_array":
            return render_rgb_array(self)
        return super().render()

    def update_metadata(self, video_real_time_ratio: int = 2) -> None:
        """render() is called once per step, so frames come at the policy frequency (no 2x speed-up)."""
        fps = self.config["simulation_frequency" if self._record_video_wrapper else "policy_frequency"]
        # AbstractEnv.metadata is a class attribute highway-env leaves untyped.
        self.metadata = {**type(self).metadata, "render_fps": fps}  # type: ignore[misc, has-type]

    def _is_truncated(self) -> bool:
        """The time limit, or the end of a replayed recording."""
        return bool(super()._is_truncated() or (self.replay is not None and self.replay.finished()))

    def _is_terminated(self) -> bool:
        return bool(
            self.config["terminate_on_ego_crash"]
            and self.vehicle.crashed
            or self.config["offroad_terminal"]
            and not self.vehicle.on_road
        )
