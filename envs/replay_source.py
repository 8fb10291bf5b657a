"""Recorded traffic for replay: the `ReplaySource` extension point (one per data source) and the
`Recording` every source hands the env, checked once so that a bad file never half-builds a road.

A source turns its data into a `Recording`: tracks on one shared clock (`dt` s per sample, every
track sampled at every tick from its first to its last, no gaps), positions of the vehicle centres
in the env's road frame (x along the road, y across it, lane 0 centred at y = 0), and the road the
recording fits (lane count, lane width, the section of road it covers). Sources: NGSIM files
(`envs.replay_ngsim.NGSIMSource`) and arrays (`ArraySource`, e.g. a dataset episode read by
`roguesim.replay_data`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from roguesim.envs.config import MAX_LANES, VEHICLE_CLASSES
from roguesim.envs.errors import ConfigError

# A body may reach this far beyond the outer lane lines before the road cannot hold it [m].
EDGE_SLACK = 1.0
# Narrowest and widest lane a recording may fit [m].
LANE_WIDTHS = (2.5, 5.5)


@dataclass(frozen=True)
class Recording:
    """Recorded tracks on one clock, in the road frame, with the road they fit.

    Track k's samples are rows `offsets[k]:offsets[k + 1]` of `x`, `y`, at times
    `start_tick[k] * dt`, `(start_tick[k] + 1) * dt`, ... of the recording clock (0: the replay's
    first instant)."""

    name: str  # the file or dataset it came from (named in every refusal)
    dt: float  # [s] between samples
    vehicle_id: np.ndarray  # (tracks,) ids as recorded
    vehicle_class: tuple[str, ...]  # (tracks,) envs.config.VEHICLE_CLASSES names
    length: np.ndarray  # (tracks,) [m]
    width: np.ndarray  # (tracks,) [m]
    start_tick: np.ndarray  # (tracks,) int, first sample's tick (>= 0)
    offsets: np.ndarray  # (tracks + 1,) int
    x: np.ndarray  # (samples,) centre along the road [m]
    y: np.ndarray  # (samples,) centre across it [m], lane 0 at 0
    lanes: int
    lane_width: float  # [m]
    section: tuple[float, float]  # [m] the stretch of road the recording covers (centres)
    x_shift: float = 0.0  # added to the source's x so the road starts at 0 [m]
    y_shift: float = 0.0  # added to the source's y so lane 0's centre is at 0 [m]

    @property
    def ticks(self) -> int:
        """Number of recorded instants (the last one is tick ticks - 1)."""
        counts = np.diff(self.offsets)
        return int((self.start_tick + counts).max()) if counts.size else 0

    @property
    def duration(self) -> float:
        """[s] from the first recorded instant to the last."""
        return (self.ticks - 1) * self.dt

    @functools.cached_property
    def counts(self) -> np.ndarray:
        """(tracks,) samples per track."""
        return np.diff(self.offsets)

    def at(self, tick: float, tracks: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(tracks, x, y, vx, vy) of the tracks recorded at `tick` (fractional: linear interpolation
        between samples; velocities from the segment's slope), among `tracks` (default all)."""
        k = np.arange(self.vehicle_id.size) if tracks is None else np.asarray(tracks, dtype=np.int64)
        n = self.counts[k]
        u = tick - self.start_tick[k]
        eps = 1e-9
        on = (u >= -eps) & (u <= n - 1 + eps)
        k, n, u = k[on], n[on], u[on]
        # np.minimum / np.maximum: np.clip costs more than the rest on a few dozen tracks.
        j = np.minimum(np.maximum(np.floor(u + eps).astype(np.int64), 0), np.maximum(n - 2, 0))
        w = np.minimum(np.maximum(u - j, 0.0), 1.0)
        a = self.offsets[k] + j
        b = np.minimum(a + 1, self.offsets[k] + n - 1)  # a one-sample track stands still
        xa, ya = self.x[a], self.y[a]
        dx, dy = self.x[b] - xa, self.y[b] - ya
        return k, xa + w * dx, ya + w * dy, dx / self.dt, dy / self.dt


@runtime_checkable
class ReplaySource(Protocol):
    """A source of recorded traffic: `load` returns the checked `Recording` from `start` seconds."""

    @property
    def name(self) -> str:
        """What the source reads (named in every refusal)."""
        ...

    def load(self, start: float, vehicles: tuple[int, ...] | None) -> Recording:
        """The recording from `start` [s of the source's clock], only `vehicles` (None: every one)."""
        ...


def class_for(length: np.ndarray, ngsim_class: np.ndarray) -> tuple[str, ...]:
    """A vehicle class name per vehicle from its length [m] and NGSIM v_Class (1 motorcycle, 2 car,
    3 truck, 0 unknown): the class whose body is nearest in length among the allowed ones."""
    light = ("small_car", "car", "suv", "van")
    heavy = ("truck", "heavy_truck")
    names = []
    for length_m, code in zip(np.asarray(length, dtype=float).tolist(), np.asarray(ngsim_class).tolist()):
        allowed = (
            heavy if code == 3 else ("small_car",) if code == 1 else light + heavy if code == 0 else light
        )
        names.append(min(allowed, key=lambda c: abs(VEHICLE_CLASSES[c].length - length_m)))
    return tuple(names)


def check_recording(rec: Recording) -> Recording:
    """Refuse (ConfigError, one line naming the source and the vehicle) a recording the road cannot
    hold: bad lane geometry, bodies off the road, bodies overlapping at the first instant."""
    where = rec.name
    if not 1 <= rec.lanes <= MAX_LANES:
        raise ConfigError(f"{where}: {rec.lanes} lanes; the road holds 1 to {MAX_LANES}")
    lo, hi = LANE_WIDTHS
    if not lo <= rec.lane_width <= hi:
        raise ConfigError(f"{where}: lane width {rec.lane_width:.2f} m is not a highway lane ({lo}-{hi} m)")
    if rec.vehicle_id.size == 0:
        raise ConfigError(f"{where}: no recorded vehicle to replay")
    w = rec.lane_width
    track = np.repeat(np.arange(rec.vehicle_id.size), np.diff(rec.offsets))
    half = rec.width[track] / 2
    off = (rec.y - half < -w / 2 - EDGE_SLACK) | (rec.y + half > (rec.lanes - 0.5) * w + EDGE_SLACK)
    if off.any():
        s = int(np.argmax(off))
        raise ConfigError(
            f"{where}: vehicle {int(rec.vehicle_id[track[s]])} at y = {rec.y[s]:.2f} m is off the road's "
            f"{rec.lanes} lanes of {w:.2f} m"
        )
    k, x, y, _, _ = rec.at(0.0)
    for a, b in overlapping_pairs(x, y, rec.length[k], rec.width[k]):
        raise ConfigError(
            f"{where}: vehicles {int(rec.vehicle_id[k[a]])} and {int(rec.vehicle_id[k[b]])} overlap at the "
            f"start (x = {x[a]:.2f} and {x[b]:.2f} m)"
        )
    return rec


def overlapping_pairs(
    x: np.ndarray, y: np.ndarray, length: np.ndarray, width: np.ndarray, margin: float = 0.0
) -> list[tuple[int, int]]:
    """Index pairs (a < b) of axis-aligned bodies closer than `margin` on both axes."""
    dx = np.abs(x[:, None] - x[None, :]) - (length[:, None] + length[None, :]) / 2
    dy = np.abs(y[:, None] - y[None, :]) - (width[:, None] + width[None, :]) / 2
    hit = np.triu((dx < margin) & (dy < margin), k=1)
    return [(int(a), int(b)) for a, b in zip(*np.nonzero(hit))]


@dataclass(frozen=True, eq=False)
class ArraySource:
    """Recorded traffic given as arrays, one row per vehicle per sample (any order): the source for
    data already in memory (a dataset episode, a test's tracks). Units: metres, seconds."""

    name: str
    time: np.ndarray  # [s], multiples of dt
    vehicle_id: np.ndarray
    x: np.ndarray  # centre along the road [m]
    y: np.ndarray  # centre across it, lane 0 at 0 [m]
    length: np.ndarray
    width: np.ndarray
    vehicle_class: np.ndarray  # class names
    dt: float
    lanes: int
    lane_width: float

    def load(self, start: float, vehicles: tuple[int, ...] | None) -> Recording:
        """The recording from `start` s (tracks begin at their first sample at or after it)."""
        tick = np.round((np.asarray(self.time, dtype=float) - start) / self.dt).astype(np.int64)
        vid = np.asarray(self.vehicle_id, dtype=np.int64)
        keep = tick >= 0
        if vehicles is not None:
            keep &= np.isin(vid, np.asarray(vehicles, dtype=np.int64))
        if not keep.any():
            raise ConfigError(f"{self.name}: no recorded vehicle at or after start = {start:g} s")
        order = np.flatnonzero(keep)[np.lexsort((tick[keep], vid[keep]))]
        vid_s, tick_s = vid[order], tick[order]
        first = np.concatenate([[True], vid_s[1:] != vid_s[:-1]])
        gap = ~first & (np.diff(tick_s, prepend=0) != 1)
        if gap.any():
            s = int(np.argmax(gap))
            raise ConfigError(
                f"{self.name}: vehicle {int(vid_s[s])}: its track has a gap "
                f"({tick_s[s - 1] * self.dt + start:g} s -> {tick_s[s] * self.dt + start:g} s)"
            )
        starts = np.flatnonzero(first)
        return check_recording(
            Recording(
                name=self.name,
                dt=self.dt,
                vehicle_id=vid_s[starts],
                vehicle_class=tuple(str(c) for c in np.asarray(self.vehicle_class)[order][starts]),
                length=np.asarray(self.length, dtype=float)[order][starts],
                width=np.asarray(self.width, dtype=float)[order][starts],
                start_tick=tick_s[starts],
                offsets=np.append(starts, order.size),
                x=np.asarray(self.x, dtype=float)[order],
                y=np.asarray(self.y, dtype=float)[order],
                lanes=int(self.lanes),
                lane_width=float(self.lane_width),
                section=(float(np.min(np.asarray(self.x)[order])), float(np.max(np.asarray(self.x)[order]))),
            )
        )


__all__ = ["ArraySource", "Recording", "ReplaySource", "check_recording", "class_for", "overlapping_pairs"]
