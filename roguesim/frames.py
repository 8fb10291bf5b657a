"""What one video frame shows, as plain arrays: `FrameState`, captured from a live env or rebuilt
from a recorded dataset episode, and `TrackStore`, the rogue vehicles' actual tracks around it.

A frame is drawn from a `FrameState`, not from the env, so the drawing can run after the
simulation has moved on and knows each rogue vehicle's actual future.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from roguesim.errors import RoguesimError
from roguesim.predictor.context import frame_context

KIND_NORMAL, KIND_ROGUE, KIND_EGO = 0, 1, 2
LOOKAHEAD_SECONDS = 5.0  # the look-ahead horizon drawn, and the actual track drawn against it


@dataclass
class FrameState:
    """Everything one frame shows, as arrays: vehicles, rogue look-aheads, the live RMSE."""

    time: float
    ids: np.ndarray  # (m,) int64 vehicle ids
    positions: np.ndarray  # (m, 2) world metres
    headings: np.ndarray  # (m,) radians
    lengths: np.ndarray  # (m,) metres
    widths: np.ndarray  # (m,) metres
    kinds: np.ndarray  # (m,) int8: KIND_NORMAL, KIND_ROGUE, KIND_EGO
    crashed: np.ndarray  # (m,) bool
    pred_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (n,) rogue ids
    pred_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))  # (n, K, 2)
    rmse: dict[float, float] = field(default_factory=dict)  # horizon seconds -> live RMSE metres
    # The sequence MNN's modes of the same rogues (empty for the other weights): paths, probabilities.
    pred_modes: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0, 2)))  # (n, M, K, 2)
    pred_mode_probs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (n, M)
    # Conflict warnings of this frame (live runs only): warned rogues' positions, conflict points.
    warned_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (w, 2) world metres
    conflict_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (c, 2) world metres

    @property
    def rogue_count(self) -> int:
        """Number of rogue vehicles on the road."""
        return int(np.count_nonzero(self.kinds == KIND_ROGUE))

    def position_of(self, vehicle_id: int) -> np.ndarray | None:
        """World position of one vehicle, or None when it is not on the road in this frame."""
        rows = np.flatnonzero(self.ids == vehicle_id)
        return self.positions[rows[0]] if rows.size else None


class TrackStore:
    """Rogue vehicles' positions over the last `capacity` frames: their actual past and future.

    A ring per vehicle id (NaN where the vehicle was absent), so memory stays bounded however long
    the clip: a streamed render keeps only the look-ahead horizon. Frames are added in order.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = max(int(capacity), 1)
        self.latest = -1  # newest frame index added
        self._ring: dict[int, np.ndarray] = {}
        self._last: dict[int, int] = {}  # last frame index each id was seen

    def add(self, index: int, ids: np.ndarray, positions: np.ndarray) -> None:
        """Record the positions of vehicles `ids` at frame `index` (not older than the newest frame)."""
        if index < self.latest:
            raise ValueError(f"TrackStore.add: frame {index} added after frame {self.latest}")
        cap = self.capacity
        for vid, pos in zip(ids.tolist(), positions):
            ring = self._ring.get(vid)
            if ring is None:
                ring = self._ring[vid] = np.full((cap, 2), np.nan)
            else:
                # Frames the vehicle missed must not show what the ring held `capacity` frames ago.
                missed = np.arange(self._last[vid] + 1, index)[-cap:]
                ring[missed % cap] = np.nan
            ring[index % cap] = pos
            self._last[vid] = index
        if index > self.latest and index % cap == 0:
            for vid in [v for v, last in self._last.items() if last <= index - cap]:
                del self._ring[vid], self._last[vid]  # gone for longer than the window
        self.latest = max(self.latest, index)

    def add_frame(self, index: int, frame: FrameState) -> None:
        """Record the rogue vehicles of one frame."""
        rogue = frame.kinds == KIND_ROGUE
        self.add(index, frame.ids[rogue], frame.positions[rogue])

    def future(self, vehicle_id: int, index: int, steps: int) -> np.ndarray:
        """Positions at frames index..index+steps (as far as recorded) while the vehicle stays, (k, 2)."""
        return self._run(vehicle_id, index, index + steps + 1, forward=True)

    def past(self, vehicle_id: int, index: int, steps: int) -> np.ndarray:
        """Positions at frames index, index-1, ..., index-steps (newest first), (k, 2)."""
        return self._run(vehicle_id, index - steps, index + 1, forward=False)

    def _run(self, vehicle_id: int, start: int, stop: int, forward: bool) -> np.ndarray:
        ring = self._ring.get(vehicle_id)
        if ring is None:
            return np.zeros((0, 2))
        oldest = max(self.latest - self.capacity + 1, 0)
        if forward and start < oldest:
            return np.zeros((0, 2))  # that frame has left the window: its future is unknown here
        start = max(start, oldest)
        stop = min(stop, self._last[vehicle_id] + 1)
        if stop <= start:
            return np.zeros((0, 2))
        pts = ring[np.arange(start, stop) % self.capacity]
        if not forward:
            pts = pts[::-1]
        # The run ends at the first frame the vehicle is absent (before it appeared, or after it
        # left the road: a recycled vehicle comes back with a new id).
        gaps = np.flatnonzero(np.isnan(pts[:, 0]))
        return pts[: gaps[0]] if gaps.size else pts


def actual_tracks(
    tracks: TrackStore, frame: FrameState, index: int, steps: int, future: bool
) -> dict[int, np.ndarray]:
    """Each rogue vehicle's actual future (frames index..index+steps) or past, keyed by id."""
    out: dict[int, np.ndarray] = {}
    for vid in frame.ids[frame.kinds == KIND_ROGUE].tolist():
        pts = tracks.future(vid, index, steps) if future else tracks.past(vid, index, steps)
        if len(pts) > 1:
            out[vid] = pts
    return out


# ----- frames from a live env ---------------------------------------------------------------------


def frame_from_env(env: Any, info: dict | None = None) -> FrameState:
    """The current state of `env` (wrapped or not) as a FrameState, with its online predictions."""
    from roguesim.envs import traffic_snapshot

    base = env.unwrapped
    snap = traffic_snapshot(base)
    kinds = np.where(snap.is_rogue, KIND_ROGUE, KIND_NORMAL).astype(np.int8)
    kinds[snap.vehicle_id == 0] = KIND_EGO
    pred_ids, pred_pos, rmse = _online_predictions(base, info or {})
    current = getattr(getattr(base, "online_predictor", None), "current", None)
    modes, probs = np.zeros((0, 0, 0, 2)), np.zeros((0, 0))
    if current is not None and getattr(current, "modes", None) is not None:
        modes, probs = current.modes[current.ready], current.mode_probs[current.ready]
    warned, points = _conflict_marks(base)
    return FrameState(
        time=snap.time,
        ids=snap.vehicle_id,
        positions=snap.positions,
        headings=snap.heading,
        lengths=snap.length,
        widths=snap.width,
        kinds=kinds,
        crashed=snap.crashed,
        pred_ids=pred_ids,
        pred_positions=pred_pos,
        rmse=rmse,
        pred_modes=modes,
        pred_mode_probs=probs,
        warned_xy=warned,
        conflict_points=points,
    )


def _conflict_marks(base: Any) -> tuple[np.ndarray, np.ndarray]:
    """Where to draw this step's conflict warnings (envs.overlay.conflict_marks), if the env warns."""
    from roguesim.envs.overlay import conflict_marks

    op, conflicts = getattr(base, "online_predictor", None), getattr(base, "conflicts", None)
    if op is None or conflicts is None:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return conflict_marks(op.current.ids, op.current.observed, conflicts)


def _online_predictions(base: Any, info: dict) -> tuple[np.ndarray, np.ndarray, dict[float, float]]:
    """(ids, world positions (n, K, 2)) of the rogue vehicles with a look-ahead, and the live RMSE.

    Read from the env's online predictor (envs.online), which owns the MNN states; nothing here
    predicts.
    """
    op = getattr(base, "online_predictor", None)
    if op is None:
        return np.zeros(0, np.int64), np.zeros((0, 0, 2)), {}
    acc = info.get("prediction_accuracy")
    return _ready_predictions(op, dict(zip(acc["horizons"], acc["mnn"])) if acc else op.rmse())


def _ready_predictions(op: Any, rmse: dict) -> tuple[np.ndarray, np.ndarray, dict[float, float]]:
    current = op.current
    ready = np.asarray(current.ready, bool)
    # A horizon with no matured prediction yet is None (or NaN): shown as "--".
    clean = {float(h): float("nan") if v is None else float(v) for h, v in rmse.items()}
    return current.ids[ready], current.positions[ready], clean


def env_frames(env: Any, steps: int) -> Iterator[FrameState]:
    """Step a reset env up to `steps` times (the shared episode loop), one FrameState after each step."""
    from roguesim.episode import run_steps

    base = env.unwrapped
    for step in run_steps(env, steps):
        yield frame_from_env(base, step.info)


# ----- frames from a recorded episode -------------------------------------------------------------


def recorded_frames(table: Any, dt: float, predictor: Any | None = None) -> Iterator[FrameState]:
    """FrameStates of a recorded episode (an Arrow table in the dataset schema), frame by frame.

    With `predictor` (an envs.online `OnlinePredictor` at the recording's dt), each frame's rogue
    positions are fed to it, as the env feeds its own, and the frame carries its look-aheads.
    """
    cols = {
        name: table.column(name).to_numpy()
        for name in ("frame", "time", "vehicle_id", "x", "y", "heading", "length", "width")
    }
    rogue = np.asarray(table.column("is_rogue").to_numpy(), bool)
    crashed = np.asarray(table.column("crashed").to_numpy(), bool)
    lane = table.column("lane").to_numpy().astype(np.int64)
    vx = table.column("vx").to_numpy()
    frame = cols["frame"]
    bounds = np.flatnonzero(np.r_[True, np.diff(frame) != 0, True])
    if predictor is not None:
        predictor.reset()
    for a, b in zip(bounds[:-1], bounds[1:]):
        ids = cols["vehicle_id"][a:b].astype(np.int64)
        pos = np.column_stack([cols["x"][a:b], cols["y"][a:b]])
        kinds = np.where(rogue[a:b], KIND_ROGUE, KIND_NORMAL).astype(np.int8)
        kinds[ids == 0] = KIND_EGO
        time = float(cols["time"][a])
        rmse: dict[float, float] = {}
        pred_ids, pred_pos = np.zeros(0, np.int64), np.zeros((0, 0, 2))
        if predictor is not None:
            r = np.flatnonzero(rogue[a:b])
            context = None
            if predictor.params.context_inputs:
                # The recorded frame's traffic context, as the env computes it live.
                context = frame_context(
                    cols["x"][a:b], lane[a:b], vx[a:b], r, predictor.params.context_inputs
                )
            predictor.observe(ids[r], pos[r], time, context)
            pred_ids, pred_pos, rmse = _ready_predictions(predictor, predictor.rmse())
        yield FrameState(
            time=time,
            ids=ids,
            positions=pos,
            headings=cols["heading"][a:b],
            lengths=cols["length"][a:b],
            widths=cols["width"][a:b],
            kinds=kinds,
            crashed=crashed[a:b],
            pred_ids=pred_ids,
            pred_positions=pred_pos,
            rmse=rmse,
        )


# ----- the camera ---------------------------------------------------------------------------------


class Camera:
    """Follows one vehicle id while it is on the road, the ego otherwise."""

    def __init__(self, follow: int = 0) -> None:
        self.follow = follow

    def centre(self, frame: FrameState) -> np.ndarray:
        """World point the frame looks at."""
        pos = frame.position_of(self.follow)
        if pos is None:
            pos = frame.position_of(0)
        return pos if pos is not None else frame.positions.mean(axis=0)


NEAREST_ROGUE = -1  # `follow` value: the rogue nearest ahead of the ego in the first frame


def check_follow(frame: FrameState, follow: int, where: str = "follow") -> int:
    """The id to follow: the ego (0) or a rogue vehicle on the road in `frame` (NEAREST_ROGUE: the
    one nearest ahead of the ego, else the nearest behind); RoguesimError if there is none."""
    if follow == 0:
        return 0
    is_rogue = frame.kinds == KIND_ROGUE
    rogue_ids = frame.ids[is_rogue]
    if follow == NEAREST_ROGUE:
        ego = frame.position_of(0)
        if not len(rogue_ids) or ego is None:
            raise RoguesimError(f"{where} = rogue: no rogue vehicle on the road at the start")
        dx = frame.positions[is_rogue, 0] - ego[0]
        order = np.where(dx >= 0, dx, np.inf) if np.any(dx >= 0) else -dx
        return int(rogue_ids[int(np.argmin(order))])
    if follow not in rogue_ids:
        some = ", ".join(str(i) for i in sorted(rogue_ids.tolist())[:12])
        raise RoguesimError(
            f"{where} = rogue:{follow}: no such rogue vehicle at the start; rogue ids: {some}, ..."
        )
    return follow
