"""Scripted events: "vehicle 3 brakes at -6 m/s^2 for 2 s at t = 20 s", "rogue 7 cuts in at t = 12 s".

`config["events"]` is a list of tables, each with `t` (s, simulation time), `vehicle` (vehicle_id)
and `action`:
- `"brake"`: with `deceleration` (m/s^2, > 0) and `duration` (s): the vehicle brakes at least that
  hard (harder when its driver must, up to its braking limit) until the duration is over or it
  stops. Written into the traffic table's acceleration bounds, so the kernels apply it.
- `"cut_in"`: a cut-in rogue makes its next cut-in attempt now (the kernels still look for a gap).
An event whose vehicle is not on the road at its time, or (for `cut_in`) is not a cut-in rogue, is
reported as not applied. Every event appears once in `info["scripted_events"]` of the step it fell in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from roguesim.envs.errors import ConfigError
from roguesim.envs.traffic_arrays import K_CUTIN, F, I

ACTIONS = {"brake": ("deceleration", "duration"), "cut_in": ()}
MAX_DECELERATION = 12.0  # m/s^2: beyond any tyre's grip on a dry road
MAX_EVENTS = 10_000


@dataclass(frozen=True)
class ScriptedEvent:
    """One validated event."""

    t: float
    vehicle: int
    action: str
    deceleration: float = 0.0
    duration: float = 0.0

    def record(self, applied: bool, why: str = "") -> dict[str, Any]:
        """The event as `info["scripted_events"]` reports it."""
        out: dict[str, Any] = {
            "t": self.t,
            "vehicle": self.vehicle,
            "action": self.action,
            "applied": applied,
        }
        if self.action == "brake":
            out.update(deceleration=self.deceleration, duration=self.duration)
        if why:
            out["why"] = why
        return out


def _fail(where: str, why: str) -> None:
    raise ConfigError(f"config key {where}: {why}")


def _number(where: str, value: Any, low: float, high: float, open_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        _fail(where, f"{value!r} is not a number")
    x = float(value)
    if not math.isfinite(x) or x < low or (open_low and x == low) or x > high:
        side = ">" if open_low else ">="
        _fail(where, f"{value!r} is out of range (expected {side} {low:g} and <= {high:g})")
    return x


def parse_events(value: Any) -> tuple[ScriptedEvent, ...]:
    """`config["events"]` validated into events sorted by time; ConfigError naming the event and key."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        _fail("'events'", f"expected a list of events, got {type(value).__name__}")
    if len(value) > MAX_EVENTS:
        _fail("'events'", f"{len(value)} events; at most {MAX_EVENTS}")
    events = []
    for k, raw in enumerate(value):
        where = f"'events[{k}]'"
        if not isinstance(raw, Mapping):
            _fail(where, f"expected a table with t, vehicle and action, got {raw!r}")
        action = raw.get("action")
        if action not in ACTIONS:
            _fail(f"'events[{k}].action'", f"{action!r}; expected one of {', '.join(ACTIONS)}")
        known = {"t", "vehicle", "action", *ACTIONS[action]}
        for key in raw:
            if key not in known:
                _fail(
                    f"'events[{k}].{key}'",
                    f"unknown for action {action!r} (known: {', '.join(sorted(known))})",
                )
        for key in ("t", "vehicle", *ACTIONS[action]):
            if key not in raw:
                _fail(
                    f"'events[{k}].{key}'", f"missing (a {action!r} event needs {', '.join(sorted(known))})"
                )
        vehicle = raw["vehicle"]
        if (
            isinstance(vehicle, bool)
            or not isinstance(vehicle, (int, np.integer))
            or not 0 <= vehicle < 2**31
        ):
            _fail(f"'events[{k}].vehicle'", f"{vehicle!r}: expected a vehicle_id (an integer >= 0)")
        event = ScriptedEvent(
            t=_number(f"'events[{k}].t'", raw["t"], 0.0, 1e7),
            vehicle=int(vehicle),
            action=str(action),
            deceleration=_number(
                f"'events[{k}].deceleration'", raw.get("deceleration", 1.0), 0.0, MAX_DECELERATION, True
            ),
            duration=_number(f"'events[{k}].duration'", raw.get("duration", 1.0), 0.0, 1e7, True),
        )
        events.append(event)
    return tuple(sorted(events, key=lambda e: e.t))


class EventScript:
    """The events of one episode: applies each when its time comes, and ends the brakes it started."""

    def __init__(self, events: tuple[ScriptedEvent, ...]) -> None:
        self._pending = list(events)
        # Braking vehicles: (vehicle_id, end time, deceleration, saved ACC_MAX, saved BRAKE_MAX).
        self._braking: list[tuple[int, float, float, float, float]] = []
        self.reported: list[dict[str, Any]] = []  # this step's records; the env clears it each step

    def apply(self, f: np.ndarray, i: np.ndarray, now: float, dt: float) -> None:
        """Start the events due at `now` (s) and end the brakes that are over, on the tables in place
        (before the tick of length `dt` that starts at `now`)."""
        if self._braking:
            self._end_brakes(f, i, now, dt)
        while self._pending and self._pending[0].t <= now + 1e-9:
            event = self._pending.pop(0)
            rows = np.flatnonzero((i[:, I.VID] == event.vehicle) & (i[:, I.ALIVE] == 1))
            if not len(rows) or i[rows[0], I.EXTERNAL]:
                why = "not on the road" if not len(rows) else "driven outside the traffic table"
                self.reported.append(
                    event.record(False, f"vehicle {event.vehicle} is {why} at t = {now:g} s")
                )
                continue
            row = int(rows[0])
            if event.action == "cut_in":
                if i[row, I.KIND] != K_CUTIN:
                    self.reported.append(
                        event.record(False, f"vehicle {event.vehicle} is not a cut-in rogue")
                    )
                    continue
                f[row, F.CUT_NEXT] = f[row, F.CLOCK]  # its next attempt: now
            else:
                saved = (f[row, F.ACC_MAX], f[row, F.BRAKE_MAX])
                self._braking.append((event.vehicle, now + event.duration, event.deceleration, *saved))
                # The kernels clip acceleration to [-BRAKE_MAX, ACC_MAX]: a negative upper bound brakes.
                f[row, F.ACC_MAX] = -event.deceleration
                f[row, F.BRAKE_MAX] = max(f[row, F.BRAKE_MAX], event.deceleration)
            self.reported.append(event.record(True))

    def _end_brakes(self, f: np.ndarray, i: np.ndarray, now: float, dt: float) -> None:
        still = []
        for vehicle, end, deceleration, acc_max, brake_max in self._braking:
            rows = np.flatnonzero((i[:, I.VID] == vehicle) & (i[:, I.ALIVE] == 1))
            if not len(rows):
                continue  # left the road (recycled): its row belongs to another vehicle now
            row = int(rows[0])
            # Over, or stopped: one more tick at this deceleration would take the speed below zero.
            if now + 1e-9 >= end or f[row, F.SPEED] <= deceleration * dt:
                f[row, F.ACC_MAX], f[row, F.BRAKE_MAX] = acc_max, brake_max
            else:
                still.append((vehicle, end, deceleration, acc_max, brake_max))
        self._braking = still
