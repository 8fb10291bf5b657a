"""Replay of recorded traffic in rogue-highway-v0: recorded vehicles as rows written from the recording.

Every recorded vehicle is a row of the traffic tables (I.EXTERNAL: the kernels do not drive it)
whose state is written from the recording at every tick, interpolated linearly between the
recording's samples (NGSIM's 10 Hz to the env's 20 Hz), so the observation, the online predictor,
the conflict warnings and the rendering read it as any other vehicle. It appears at its first
sample and leaves after its last. The ego is placed in the widest gap at the start and driven as
usual. Reactive mode: a recorded vehicle that, moving as recorded, would come within
`safety_distance` of a simulated vehicle (the ego, an injected rogue, an earlier switched vehicle)
in the next REACTIVE_HORIZON seconds becomes a human driver (IDM/MOBIL) from that tick on.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from highway_env.road.lane import LineType, StraightLane

from roguesim.envs.array_road import ArrayRoad
from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import is_heavy
from roguesim.envs.errors import ConfigError
from roguesim.envs.lanes import FastRoadNetwork, FastStraightLane
from roguesim.envs.placement import LIGHT_ONLY, START_HEADWAY, apportion, spawn_spot
from roguesim.envs.replay_config import check_replay, replay_source
from roguesim.envs.replay_source import Recording
from roguesim.envs.traffic_arrays import CLASSES, KIND_CODE, F, I, RoadGeometry

REACTIVE_HORIZON = 1.0  # [s] look-ahead of the reactive switch
_REACTIVE_SAMPLES = (0.0, 0.25, 0.5, 0.75, 1.0)  # fractions of the horizon checked
ROAD_START = 50.0  # [m] of road before the recorded section's first centre
ROAD_AFTER = 300.0  # [m] of road beyond its last (the ego may drive on past the recording)
EGO_CLEARANCE = 8.0  # [m] bumper to bumper ahead of and behind the ego at the start
EXIT_MARGIN = 30.0  # [m] beyond the section a simulated vehicle leaves the road (rogues re-enter)
WAITING, ON_ROAD, LEFT, SWITCHED = 0, 1, 2, 3


def replay_network(rec: Recording, speed_limit: float) -> FastRoadNetwork:
    """The straight road of the recording's lanes and lane width, from x = 0 past its section."""
    net = FastRoadNetwork()
    length = rec.section[1] + ROAD_AFTER
    w = rec.lane_width
    for k in range(rec.lanes):
        lines = [
            LineType.CONTINUOUS_LINE if k == 0 else LineType.STRIPED,
            LineType.CONTINUOUS_LINE if k == rec.lanes - 1 else LineType.NONE,
        ]
        lane = StraightLane([0.0, k * w], [length, k * w], width=w, line_types=lines, speed_limit=speed_limit)
        net.add_lane("0", "1", FastStraightLane.from_lane(lane))
    return net


class ReplayRoad(ArrayRoad):
    """An ArrayRoad whose recorded rows are written from the recording before every move."""

    def __init__(self, *args: Any, replay: Replay, **kwargs: Any) -> None:
        self.replay = replay
        super().__init__(*args, **kwargs)

    def step(self, dt: float) -> None:
        """Recorded rows take the next instant's state (the others decided on this one), then the
        traffic moves and collisions are found as on any road."""
        self.replay.advance(self)
        super().step(dt)


class Replay:
    """One replayed recording in an env: its settings, and the rows of its vehicles this episode."""

    def __init__(self, settings: dict, sim_dt: float) -> None:
        self.settings = dict(settings)
        rec = replay_source(settings).load(float(settings["start"]), settings["vehicles"])
        shift = max(0.0, ROAD_START - rec.section[0])  # the road starts at x = 0
        if shift:
            rec = dataclasses.replace(
                rec, x=rec.x + shift, section=(rec.section[0] + shift, rec.section[1] + shift), x_shift=shift
            )
        if rec.vehicle_id.min() < 1:
            low = int(rec.vehicle_id.min())
            raise ConfigError(f"{rec.name}: vehicle id {low}; replayed ids must be >= 1 (0 is the ego)")
        self.rec = rec
        self.ratio = sim_dt / rec.dt  # recording ticks per env tick
        self.sim_dt = sim_dt
        self.kind = KIND_CODE["recorded" if settings["predict"] == "all" else "normal"]
        heavy = np.array([is_heavy(VEHICLE_CLASSES[c]) for c in rec.vehicle_class], dtype=np.int64)
        self._class_code = np.array([CLASSES.index(c) for c in rec.vehicle_class], dtype=np.int64)
        self._heavy = heavy
        # Mean recorded speed of each track: the desired speed of its driver if it is switched.
        first, last = rec.offsets[:-1], rec.offsets[1:] - 1
        span = np.maximum(last - first, 1) * rec.dt
        self._mean_speed = np.maximum(np.abs(rec.x[last] - rec.x[first]) / span, 1.0)
        self.reset_state()
        self._env: Any = None  # the env whose drivers a switched vehicle gets (set by place)

    # ----- reset -----------------------------------------------------------------------------------

    def geometry(self) -> RoadGeometry:
        """The kernels' road: the recording's lanes and lane width."""
        return RoadGeometry(self.rec.lanes, self.rec.lane_width)

    def reset_state(self) -> None:
        """No recorded vehicle on the road yet, none switched, the clock at the first instant."""
        n = self.rec.vehicle_id.size
        self.row = np.full(n, -1, dtype=np.int64)
        self.state = np.zeros(n, dtype=np.int8)
        self.tick = 0
        self.rogue_ids: dict[int, str] = {}  # injected rogue vehicle_id -> behaviour
        self.switched: list[dict] = []  # every reactive switch this episode
        self._reported = 0  # of them already in an info

    def place(self, env: Any) -> None:
        """Reset: the recorded vehicles at the first instant, the ego in the widest gap, the rogues."""
        self.reset_state()
        self._env = env
        road = env.road
        env._next_vehicle_id = int(self.rec.vehicle_id.max()) + 1  # new vehicles never reuse a recorded id
        lane, x, speed = self._ego_spot(env.config["initial_lane_id"])
        env.controlled_vehicles = [env._make_ego(lane, x)]
        road.vehicles = list(env.controlled_vehicles)
        env._setup_ego_row(lane, x)
        if road.ego_external:
            env.vehicle.speed = speed
            road.mirror_ego()
        else:
            road.traffic.f[0, F.SPEED] = speed
            road.sync_ego()
        self.write(road, 0.0)
        self._inject_rogues(env)

    def _ego_spot(self, lane_wanted: int | None) -> tuple[int, float, float]:
        """(lane, x, speed) of the ego: the middle of the widest gap between two recorded vehicles
        of a lane at the first instant (else just ahead of a lane's first vehicle), at its leader's
        speed capped to a START_HEADWAY time headway."""
        rec = self.rec
        k, x, y, vx, _ = rec.at(0.0)
        lane = np.clip(np.rint(y / rec.lane_width), 0, rec.lanes - 1).astype(np.int64)
        ego = VEHICLE_CLASSES["car"].length
        need = ego + 2 * EGO_CLEARANCE
        if lane_wanted is not None and lane_wanted >= rec.lanes:
            raise ConfigError(
                f"config key 'initial_lane_id' = {lane_wanted}: the recording has {rec.lanes} lanes"
            )
        best: tuple[float, int, float, float] | None = None  # gap, lane, x, speed
        for k_lane in range(rec.lanes) if lane_wanted is None else [lane_wanted]:
            on = np.flatnonzero(lane == k_lane)
            on = on[np.argsort(x[on])]
            front, rear = x[on] + rec.length[k[on]] / 2, x[on] - rec.length[k[on]] / 2
            gaps = rear[1:] - front[:-1]
            if gaps.size and gaps.max() >= need:
                j = int(np.argmax(gaps))
                if best is None or gaps[j] > best[0]:
                    best = (float(gaps[j]), k_lane, float(front[j] + rear[j + 1]) / 2, float(vx[on[j + 1]]))
            elif best is None and on.size and front[-1] + EGO_CLEARANCE + ego <= rec.section[1]:
                best = (0.0, k_lane, float(front[-1]) + EGO_CLEARANCE + ego / 2, float(vx[on[-1]]))
            elif best is None and not on.size:
                best = (0.0, k_lane, (rec.section[0] + rec.section[1]) / 2, 25.0)
        if best is None:
            raise ConfigError(f"{rec.name}: no gap of {need:g} m for the ego among the recorded vehicles")
        gap, k_lane, ego_x, speed = best
        room = gap / 2 + ego / 2 + EGO_CLEARANCE if gap else math.inf  # front to front to the leader
        return k_lane, ego_x, float(max(0.0, min(speed, room / START_HEADWAY)))

    def _inject_rogues(self, env: Any) -> None:
        """`rogues` rogue vehicles spread over the section where the recorded traffic leaves room."""
        n = int(self.settings["rogues"])
        if not n:
            return
        cfg, road, rec = env.config, env.road, self.rec
        kinds = apportion(cfg["rogue"]["behaviours"], n)
        kinds = [kinds[j] for j in env.np_random.permutation(len(kinds))]
        lo, hi = rec.section
        for j, kind in enumerate(kinds):
            vclass = env._draw_class(heavy=kind not in LIGHT_ONLY)
            entry = self._spot(road, lo + (j + 0.5) / n * (hi - lo), vclass)
            if entry is None:
                raise ConfigError(
                    f"config key 'replay.rogues' = {n}: no room for rogue {j + 1} among the recorded vehicles"
                )
            lane, x, speed = entry
            target = env._draw_target_speed(vclass)
            row = env._make_vehicle(kind, vclass, lane, x, min(speed, target), target)
            self.rogue_ids[int(road.traffic.i[row, I.VID])] = kind

    def _spot(self, road: ArrayRoad, x: float, vclass: str) -> tuple[int, float, float] | None:
        c = VEHICLE_CLASSES[vclass]
        g = road.geometry
        _, table = road.rows_table()
        spot = spawn_spot(table, x, c.length, g.lane_width, is_heavy(c), g.lanes, g.lane_width)
        if spot is None:
            return None
        lane, speed, room_ahead, x_spot = spot
        speed = 25.0 if speed is None else speed
        return lane, x_spot, min(speed, room_ahead / START_HEADWAY)

    # ----- every tick ------------------------------------------------------------------------------------

    def advance(self, road: ArrayRoad) -> None:
        """Called before the move of each tick: recorded rows take the state of the next instant."""
        self.tick += 1
        self.write(road, self.tick * self.ratio)

    def write(self, road: ArrayRoad, tick: float) -> None:
        """Rows of the vehicles recorded at `tick` (recording ticks) hold their recorded state; those
        recorded no more leave; in reactive mode the ones about to meet a simulated vehicle switch."""
        rec, t = self.rec, road.traffic
        k, x, y, vx, vy = rec.at(tick, np.flatnonzero(self.state <= ON_ROAD))
        present = np.zeros(self.state.size, dtype=bool)
        present[k] = True
        for track in np.flatnonzero((self.state == ON_ROAD) & ~present).tolist():
            road.remove_row(int(self.row[track]))  # its recording has ended: it leaves the road
            self.state[track], self.row[track] = LEFT, -1
        fresh = self.state[k] == WAITING
        for track in k[fresh].tolist():
            self.row[track] = self._new_row(road, track)
            self.state[track] = ON_ROAD
        if self.settings["reactive"] and k.size:
            switch = self._about_to_meet(road, k, tick)
            if switch.any():
                self._switch(road, k[switch], x[switch], y[switch], vx[switch], vy[switch])
                keep = ~switch
                k, x, y, vx, vy, fresh = k[keep], x[keep], y[keep], vx[keep], vy[keep], fresh[keep]
        rows = self.row[k]
        f, i = t.f, t.i
        speed = np.hypot(vx, vy)
        f[rows, F.ACC] = np.where(fresh, 0.0, (speed - f[rows, F.SPEED]) / self.sim_dt)
        f[rows, F.X], f[rows, F.Y] = x, y
        f[rows, F.SPEED], f[rows, F.V0] = speed, speed
        f[rows, F.HEADING] = np.arctan2(vy, vx)
        f[rows, F.STEER] = 0.0
        lane = np.minimum(np.maximum(np.rint(y / rec.lane_width), 0), rec.lanes - 1).astype(np.int64)
        i[rows, I.LANE] = i[rows, I.TARGET] = i[rows, I.MOVE_LANE] = lane
        i[rows, I.IMPACT] = 0  # the recording is the truth: no collision push
        f[rows, F.IMPACT_X] = f[rows, F.IMPACT_Y] = 0.0
        road.changed()

    def _new_row(self, road: ArrayRoad, track: int) -> int:
        """A row for a recorded vehicle entering the road (its state is written right after)."""
        rec, t = self.rec, road.traffic
        row = t.free_row()
        t.f[row] = 0.0
        t.i[row] = 0
        t.i[row, I.ALIVE], t.i[row, I.VID], t.i[row, I.KIND] = 1, int(rec.vehicle_id[track]), self.kind
        t.i[row, I.VCLASS], t.i[row, I.HEAVY] = self._class_code[track], self._heavy[track]
        t.i[row, I.EXTERNAL], t.i[row, I.HUMAN] = 1, 0
        length, width = float(rec.length[track]), float(rec.width[track])
        t.f[row, F.LENGTH], t.f[row, F.WIDTH], t.f[row, F.DIAG] = length, width, math.hypot(length, width)
        t.f[row, F.BRAKE_MAX] = VEHICLE_CLASSES[rec.vehicle_class[track]].brake_max
        return row

    def _about_to_meet(self, road: ArrayRoad, k: np.ndarray, tick: float) -> np.ndarray:
        """Which of the recorded tracks `k` (on the road at `tick`) would come within safety_distance
        (along the road, bodies overlapping across it) of a simulated vehicle moving at constant
        velocity, within REACTIVE_HORIZON s."""
        t = road.traffic
        recorded = self.row[self.state == ON_ROAD]
        sim = np.setdiff1d(t.alive_rows(), recorded)
        if not sim.size:
            return np.zeros(k.size, dtype=bool)
        f = t.f
        sx, sy, sv, sh = f[sim, F.X], f[sim, F.Y], f[sim, F.SPEED], f[sim, F.HEADING]
        sl, sw = f[sim, F.LENGTH], f[sim, F.WIDTH]
        hit = np.zeros(k.size, dtype=bool)
        margin = float(self.settings["safety_distance"])
        pos = {int(v): j for j, v in enumerate(k.tolist())}
        for frac in _REACTIVE_SAMPLES:
            tau = frac * REACTIVE_HORIZON
            kk, x, y, _, _ = self.rec.at(tick + tau / self.rec.dt, k)
            if not kk.size:
                continue
            ex, ey = sx + sv * np.cos(sh) * tau, sy + sv * np.sin(sh) * tau
            dx = np.abs(x[:, None] - ex[None, :]) - (self.rec.length[kk][:, None] + sl[None, :]) / 2
            dy = np.abs(y[:, None] - ey[None, :]) - (self.rec.width[kk][:, None] + sw[None, :]) / 2
            close = ((dx < margin) & (dy < 0.0)).any(axis=1)
            hit[[pos[int(v)] for v in kk[close].tolist()]] = True
        return hit

    def _switch(
        self, road: ArrayRoad, k: np.ndarray, x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray
    ) -> None:
        """Recorded vehicles become human drivers (IDM/MOBIL) in their rows, from their present state."""
        env = self._env
        t = road.traffic
        for j, track in enumerate(k.tolist()):
            row = int(self.row[track])
            vid, vclass = int(self.rec.vehicle_id[track]), self.rec.vehicle_class[track]
            speed = float(math.hypot(vx[j], vy[j]))
            lane = int(np.clip(round(y[j] / self.rec.lane_width), 0, self.rec.lanes - 1))
            rng = env._driver_rng()
            params = env._driver_params("normal", vclass, float(self._mean_speed[track]), rng)
            road.add_vehicle(
                vid, "normal", vclass, lane, float(x[j]), max(speed, 0.1), params, rng=rng, row=row
            )
            length, width = float(self.rec.length[track]), float(self.rec.width[track])
            t.f[row, F.LENGTH], t.f[row, F.WIDTH], t.f[row, F.DIAG] = length, width, math.hypot(length, width)
            t.f[row, F.Y], t.f[row, F.SPEED] = float(y[j]), speed
            t.f[row, F.HEADING] = math.atan2(vy[j], vx[j])
            self.state[track] = SWITCHED
            self.switched.append({"tick": self.tick, "time": self.tick * self.sim_dt, "vehicle_id": vid})

    def recycle(self, env: Any) -> None:
        """Simulated vehicles (switched or injected) beyond the section leave the road; an injected
        rogue re-enters at the section's start, so their number holds. Wrecks due for towing go too."""
        road, t = env.road, env.road.traffic
        rows = t.alive_rows()
        rows = rows[(rows != 0) & (t.i[rows, I.EXTERNAL] == 0)]
        lo, hi = self.rec.section
        leaving = rows[t.f[rows, F.X] > hi + EXIT_MARGIN].tolist()
        leaving += [
            int(r)
            for r in rows[t.i[rows, I.CRASHED] == 1]
            if r not in leaving and env._wreck_due(int(t.i[r, I.VID]))
        ]
        for row in leaving:
            vid = int(t.i[row, I.VID])
            kind = self.rogue_ids.get(vid)
            if kind is None:
                road.remove_row(row)
                env._crash_times.pop(vid, None)
                continue
            vclass = CLASSES[int(t.i[row, I.VCLASS])]
            road.remove_row(row)
            entry = self._spot(road, lo, vclass)
            if entry is None:
                del self.rogue_ids[vid]  # no room at the start now: this rogue is gone
                continue
            lane, x, speed = entry
            target = env._draw_target_speed(vclass)
            env._make_vehicle(kind, vclass, lane, x, min(speed, target), target, row=row)
            del self.rogue_ids[vid]
            self.rogue_ids[int(t.i[row, I.VID])] = kind
            env._crash_times.pop(vid, None)

    def finished(self) -> bool:
        """Whether the recording has ended (its last instant has been replayed)."""
        return self.tick * self.ratio >= self.rec.ticks - 1 - 1e-9

    def info(self) -> dict:
        """info["replay"]: the recording's time, vehicles on the road, and the reactive switches since
        the last report (and every one so far)."""
        new = self.switched[self._reported :]
        self._reported = len(self.switched)
        return {
            "source": self.rec.name,
            "time": self.tick * self.sim_dt,
            "recorded": int((self.state == ON_ROAD).sum()),
            "switched": [s["vehicle_id"] for s in new],
            "switched_total": len(self.switched),
            "finished": self.finished(),
        }


def replay_for(config: dict, current: Replay | None, sim_dt: float) -> Replay | None:
    """The Replay `config["replay"]` asks for: `current` when its settings are the same (the
    recording is read once, not at every reset), else a new one; None without replay."""
    settings = check_replay(config.get("replay"))
    if settings is None:
        return None
    if current is not None and current.settings == settings and current.sim_dt == sim_dt:
        return current
    return Replay(settings, sim_dt)


__all__ = ["REACTIVE_HORIZON", "Replay", "ReplayRoad", "replay_for", "replay_network"]
