"""The sequence MNN's inputs: one feature module, pure NumPy, the same offline and online.

Everything is built from per-frame arrays of every vehicle on the road (`Frame`: id, x, y, vx,
vy, lane, length, at one time), so NGSIM files, generated datasets and the live environment's
traffic table all go through the same functions (docs/mnn.md, "Sequence MNN: inputs").

Per frame and target vehicle, `frame_features` gives FRAME_FEATURES (F values):

- own state: vx, vy [m/s], lateral offset from its lane's centre [m], length [m], and how many
  lanes the frame shows to its left / right (clipped at 2);
- neighbour slots (SLOTS): leader, follower, leader's leader (own lane), nearest ahead and behind
  in the lane to the left and to the right: relative position dx, dy [m], relative velocity dvx,
  dvy [m/s] and a presence mask (1 = present). An absent slot reads dx = +-SLOT_RANGE (far
  ahead / behind), dy = dvx = dvy = 0, mask 0;
- traffic ahead: mean speed minus own of the vehicles 0-AHEAD_RANGE m ahead in the own lane, and
  their number / 10; the same mean for the left and right lanes (0 when nobody is there).

A window's input is the sequence of these vectors every `seq_dt` over the last `history_s`
seconds (`FeatureConfig.seq_steps` samples, oldest first), i.e. the 3 s of own history
(velocities, lateral offset) with the neighbours at every sample. Offline, `frames_features`
computes every row of a whole recording (one frame at a time, vectorised over the vehicles of
the frame) and `window_sequences` gathers the sequences; online, `feature_ring.FeatureRing`
keeps the last frames' rows (computed by the compiled `frame_kernel`, this module's
`frame_features` its reference) and returns the same sequences (tests/test_predictor_features.py
checks equality).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from roguesim.predictor.errors import PredictorError

FEATURE_SET = "seq-v1"  # bump whenever FRAME_FEATURES or their meaning change
SLOT_RANGE = 100.0  # m: a neighbour further than this (along the road) is absent
AHEAD_RANGE = 100.0  # m: "traffic ahead" is within this distance
SIDE_RANGE = 50.0  # m: adjacent lanes' traffic ahead is within this distance
SLOTS = ("lead", "follow", "lead2", "left_ahead", "left_behind", "right_ahead", "right_behind")
SLOT_VALUES = ("dx", "dy", "dvx", "dvy", "mask")
OWN_FEATURES = ("vx", "vy", "lat_off", "length", "lanes_left", "lanes_right")
AHEAD_FEATURES = ("ahead_dv", "ahead_count", "left_ahead_dv", "right_ahead_dv")
FRAME_FEATURES: tuple[str, ...] = (
    *OWN_FEATURES,
    *(f"{slot}_{value}" for slot in SLOTS for value in SLOT_VALUES),
    *AHEAD_FEATURES,
)


@dataclass(frozen=True)
class Road:
    """Lane geometry: lane `first_lane` is centred at y = first_centre, lanes `width` apart."""

    width: float = 4.0  # highway-env's lanes: lane 0 centred at y = 0, 4 m wide
    first_centre: float = 0.0
    first_lane: int = 0

    def centre(self, lane: np.ndarray) -> np.ndarray:
        """y of the centre of each lane id."""
        return self.first_centre + (np.asarray(lane, np.float64) - self.first_lane) * self.width

    def to_json(self) -> dict:
        """Plain JSON (stored in a weights file)."""
        return {"width": self.width, "first_centre": self.first_centre, "first_lane": self.first_lane}


HIGHWAY_ROAD = Road()
# NGSIM US-101: Local_X from the left edge, 12 ft lanes, Lane_ID 1 leftmost.
NGSIM_ROAD = Road(width=12 * 0.3048, first_centre=6 * 0.3048, first_lane=1)


@dataclass(frozen=True)
class FeatureConfig:
    """What a window's input sequence is: the feature set, its sampling and the road geometry."""

    history_s: float = 3.0
    seq_dt: float = 0.2  # seconds between the sequence's samples
    road: Road = HIGHWAY_ROAD
    feature_set: str = FEATURE_SET

    @property
    def seq_steps(self) -> int:
        """Samples in one input sequence, the current one included: as many seq_dt steps as fit
        strictly inside history_s (3 s, 0.2 s: 15 samples spanning 2.8 s, inside a window's 3 s of
        known positions at 10 or 20 Hz)."""
        return int(np.floor(self.history_s / self.seq_dt - 1e-6)) + 1

    def stride(self, dt: float) -> int:
        """Frames between two sequence samples at the data's dt (seq_dt must be a multiple)."""
        k = self.seq_dt / dt
        if abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise PredictorError(
                f"features: seq_dt {self.seq_dt:g} s is not a whole number of {dt:g} s frames"
            )
        return int(round(k))

    def to_json(self) -> dict:
        """Plain JSON (stored in a weights file, compared on load)."""
        return {
            "feature_set": self.feature_set,
            "names": list(FRAME_FEATURES),
            "history_s": self.history_s,
            "seq_dt": self.seq_dt,
            "road": self.road.to_json(),
        }

    @staticmethod
    def from_json(value: Any, where: str) -> FeatureConfig:
        """Back from `to_json`; PredictorError (one line) when the feature set is not this code's."""
        if not isinstance(value, dict):
            raise PredictorError(f"{where}: meta['features'] must be an object")
        names = value.get("names")
        fset = value.get("feature_set")
        if fset != FEATURE_SET or names != list(FRAME_FEATURES):
            n = len(names) if isinstance(names, list) else "?"
            raise PredictorError(
                f"{where}: feature set {fset!r} ({n} features) does not match this code's "
                f"{FEATURE_SET!r} ({len(FRAME_FEATURES)} features); retrain the weights"
            )
        try:
            road = Road(**value["road"])
            return FeatureConfig(float(value["history_s"]), float(value["seq_dt"]), road, FEATURE_SET)
        except (KeyError, TypeError, ValueError):
            raise PredictorError(f"{where}: meta['features'] lacks history_s, seq_dt or road") from None


@dataclass(frozen=True)
class Frame:
    """Every vehicle of one frame: arrays of shape (n,) (metres, m/s, integer lane ids)."""

    vehicle: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    lane: np.ndarray
    length: np.ndarray

    @staticmethod
    def of(vehicle, x, y, vx, vy, lane, length) -> Frame:
        """A frame from array-likes (converted, shapes checked)."""
        cols = [np.asarray(c, np.float64) for c in (x, y, vx, vy, length)]
        vid = np.asarray(vehicle, np.int64)
        ln = np.asarray(lane, np.int64)
        n = vid.shape
        if vid.ndim != 1 or any(c.shape != n for c in (*cols, ln)):
            raise PredictorError("features: frame columns must all have the same shape (n,)")
        return Frame(vid, cols[0], cols[1], cols[2], cols[3], ln, cols[4])


def _nearest(gap: np.ndarray, mask: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row the column of the nearest masked vehicle ahead (sign +1) or behind (-1), and whether any."""
    d = np.where(mask, sign * gap, np.inf)
    j = np.argmin(d, axis=1)
    has = np.isfinite(d[np.arange(len(d)), j])
    return j, has


def frame_features(frame: Frame, rows: np.ndarray | None = None, road: Road = HIGHWAY_ROAD) -> np.ndarray:
    """FRAME_FEATURES (len(rows), F) of the vehicles `rows` (default all) among every vehicle of `frame`.

    Vectorised over the rows (an r x n pairwise pass over the frame); no loop over vehicles.
    """
    n = len(frame.x)
    rows = np.arange(n) if rows is None else np.asarray(rows, np.int64)
    r = len(rows)
    out = np.zeros((r, len(FRAME_FEATURES)))
    if r == 0:
        return out
    x, y, vx, vy, lane = frame.x, frame.y, frame.vx, frame.vy, frame.lane
    gap = x[None, :] - x[rows, None]  # (r, n): how far ahead each other vehicle is
    dlane = lane[None, :] - lane[rows, None]
    other = np.ones((r, n), bool)
    other[np.arange(r), rows] = False
    near = other & (np.abs(gap) <= SLOT_RANGE)
    # Ties at equal x: an other vehicle at gap 0 counts as ahead.
    ahead, behind = near & (gap >= 0.0), near & (gap < 0.0)
    lo, hi = lane.min(), lane.max()
    own = np.stack(
        [
            vx[rows],
            vy[rows],
            y[rows] - road.centre(lane[rows]),
            frame.length[rows],
            np.minimum(lane[rows] - lo, 2),
            np.minimum(hi - lane[rows], 2),
        ],
        axis=1,
    )
    col = len(OWN_FEATURES)
    out[:, :col] = own
    ri = np.arange(r)
    lead_j, lead_has = _nearest(gap, ahead & (dlane == 0), 1.0)
    second = ahead & (dlane == 0)
    second[ri, lead_j] = False
    slot_masks = {
        "lead": (lead_j, lead_has),
        "follow": _nearest(gap, behind & (dlane == 0), -1.0),
        "lead2": _nearest(gap, second, 1.0),
        "left_ahead": _nearest(gap, ahead & (dlane == -1), 1.0),
        "left_behind": _nearest(gap, behind & (dlane == -1), -1.0),
        "right_ahead": _nearest(gap, ahead & (dlane == 1), 1.0),
        "right_behind": _nearest(gap, behind & (dlane == 1), -1.0),
    }
    for slot in SLOTS:
        j, has = slot_masks[slot]
        far = SLOT_RANGE if ("ahead" in slot or slot.startswith("lead")) else -SLOT_RANGE
        jj = np.where(has, j, 0)
        out[:, col] = np.where(has, gap[ri, jj], far)
        out[:, col + 1] = np.where(has, y[jj] - y[rows], 0.0)
        out[:, col + 2] = np.where(has, vx[jj] - vx[rows], 0.0)
        out[:, col + 3] = np.where(has, vy[jj] - vy[rows], 0.0)
        out[:, col + 4] = has
        col += len(SLOT_VALUES)
    dv = vx[None, :] - vx[rows, None]
    in_lane = other & (gap >= 0.0) & (gap <= AHEAD_RANGE) & (dlane == 0)
    count = in_lane.sum(axis=1)
    out[:, col] = np.where(count > 0, (dv * in_lane).sum(axis=1) / np.maximum(count, 1), 0.0)
    out[:, col + 1] = count / 10.0
    for k, side in enumerate((-1, 1)):
        m = other & (gap >= 0.0) & (gap <= SIDE_RANGE) & (dlane == side)
        c = m.sum(axis=1)
        out[:, col + 2 + k] = np.where(c > 0, (dv * m).sum(axis=1) / np.maximum(c, 1), 0.0)
    return out


@dataclass(frozen=True)
class FrameTable:
    """Rows of many frames (a recording or an episode): per row its frame, group and vehicle state.

    `frame` are integer frame numbers at `dt`; rows with equal (group, frame) are one frame
    (group: an NGSIM location or a dataset episode).
    """

    frame: np.ndarray
    group: np.ndarray
    vehicle: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    lane: np.ndarray
    length: np.ndarray
    dt: float

    def __len__(self) -> int:
        return int(len(self.frame))

    def frame_at(self, idx: np.ndarray) -> Frame:
        """The rows `idx` as one Frame."""
        return Frame(
            self.vehicle[idx],
            self.x[idx],
            self.y[idx],
            self.vx[idx],
            self.vy[idx],
            self.lane[idx],
            self.length[idx],
        )


def frames_features(table: FrameTable, rows: np.ndarray, road: Road = HIGHWAY_ROAD) -> np.ndarray:
    """FRAME_FEATURES (len(rows), F) of table rows `rows`, each among every vehicle of its frame.

    One `frame_features` call per frame that holds a wanted row (the loop is over frames).
    """
    rows = np.asarray(rows, np.int64)
    out = np.zeros((len(rows), len(FRAME_FEATURES)))
    if not len(rows):
        return out
    key = np.asarray(table.group, np.int64) * (1 << 40) + np.asarray(table.frame, np.int64)
    wanted_keys = np.unique(key[rows])
    # Only the frames holding a wanted row; each frame's rows in increasing order (stable sort).
    sub = np.flatnonzero(np.isin(key, wanted_keys))
    order = sub[np.argsort(key[sub], kind="stable")]
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    position = np.full(len(table), -1, np.int64)  # table row -> output row
    position[rows] = np.arange(len(rows))
    for idx in np.split(order, bounds):
        sel = idx[position[idx] >= 0]
        if sel.size:
            out[position[sel]] = frame_features(table.frame_at(idx), np.searchsorted(idx, sel), road)
    return out


def window_sequences(features: np.ndarray, ends: np.ndarray, steps: int, stride: int) -> np.ndarray:
    """Input sequences (n, steps, F): rows ends - (steps-1)*stride, ..., ends of a per-track feature array.

    `features` (N, F) holds the rows of one or more tracks back to back, each in frame order; the
    caller guarantees every window lies inside one track.
    """
    offs = (np.arange(steps) - (steps - 1)) * int(stride)
    return features[np.asarray(ends)[:, None] + offs[None, :]]
