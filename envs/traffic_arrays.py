"""The array engine's traffic state: one row per vehicle, a float table and an int table.

Row 0 is the ego. Columns are named by the constants `F` (float table, `F.X`), `I` (int table,
`I.LANE`) and `E` (cut-in events): named tuples of indices, which numba compiles in as constants, so
kernels index the raw tables by name at no cost. The compiled kernels (`envs.traffic_kernels`) and
the test oracle (`tests/traffic_oracle.py`) read and write the same layout, defined here once.
Rows are reused: a recycled vehicle takes the row of the one it replaces (with a new vehicle_id).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from roguesim.envs.config import VEHICLE_CLASSES


class FloatColumns(NamedTuple):
    """The float table's columns, by name (`F.X`); numba reads the global `F` as constants."""

    X: int
    Y: int
    HEADING: int
    SPEED: int
    ACC: int  # last applied (clipped) acceleration [m/s2]
    STEER: int  # last applied (clipped) steering [rad]
    LENGTH: int
    WIDTH: int
    DIAG: int
    V0: int  # desired speed [m/s]
    VMAX: int  # speed limiter [m/s]
    A: int  # IDM a [m/s2]
    B: int  # IDM b (> 0) [m/s2]
    ACC_MAX: int  # clip bounds [m/s2]
    BRAKE_MAX: int
    T: int  # IDM time gap [s]
    S0: int  # jam distance [m]
    POLITE: int  # MOBIL politeness, keep-right bias, threshold, safe braking, right look-ahead
    BIAS: int
    ATH: int
    SAFE_B: int
    RIGHT_LOOK: int
    LC_DELAY: int  # [s] between lane-change decisions
    LC_DUR: int  # [s] lateral move duration
    N1_AMP: int  # two lateral sinusoids: amplitude [m], angular frequency [1/s], phase
    N1_W: int
    N1_PH: int
    N2_AMP: int
    N2_W: int
    N2_PH: int
    CLOCK: int  # [s] driver's clock
    TIMER: int  # [s] since the last lane-change decision
    MOVE_START: int  # the running lateral move: start time, start offset, duration, start rate
    MOVE_FROM: int
    MOVE_DUR: int
    MOVE_RATE: int
    LATE_B: int  # tailgating: braking a late approach is planned with [m/s2]; 0 for IDM's s*
    CUT_RATE: int  # cut-in: rate, clearance, time gap, duration, time of the next attempt
    CUT_CLEAR: int
    CUT_TGAP: int
    CUT_DUR: int
    CUT_NEXT: int
    IMPACT_X: int  # pending collision push [m], applied at the next integration
    IMPACT_Y: int


class IntColumns(NamedTuple):
    """The int table's columns, by name (`I.LANE`)."""

    ALIVE: int
    VID: int
    KIND: int
    VCLASS: int
    HEAVY: int
    HUMAN: int
    EXTERNAL: int  # stepped by highway-env (the ego, user-added vehicles), only mirrored
    LANE: int
    TARGET: int
    MOVE_LANE: int
    CRASHED: int
    CUTTING: int
    IMPACT: int
    SEED: int  # the vehicle's counter-based random stream (cut-in waits)
    DRAWS: int


class EventColumns(NamedTuple):
    """The columns of one cut-in event written by the decision kernel (`E.ROW`)."""

    ROW: int
    FROM: int
    TO: int
    GAP_FRONT: int
    GAP_REAR: int
    FOLLOWER: int
    BRAKING: int


F = FloatColumns(*range(len(FloatColumns._fields)))
I = IntColumns(*range(len(IntColumns._fields)))  # noqa: E741 (the int table's columns)
E = EventColumns(*range(len(EventColumns._fields)))
N_FLOAT, N_INT, N_EVENT = len(F), len(I), len(E)

# Behaviour codes (I.KIND); the ego is "normal" when on autopilot. "recorded": a replayed vehicle
# tracked by the online predictor (envs.replay, `predict: "all"`); the kernels never drive it.
KINDS: tuple[str, ...] = ("normal", "zigzag", "cutin", "speeding", "tailgating", "recorded")
KIND_CODE = {name: k for k, name in enumerate(KINDS)}
CLASSES: tuple[str, ...] = tuple(VEHICLE_CLASSES)  # class codes (I.VCLASS) to names
K_CUTIN = KIND_CODE["cutin"]


@dataclass(frozen=True)
class RoadGeometry:
    """The straight road the kernels drive on: parallel lanes along +x, lane 0 at y = 0."""

    lanes: int
    lane_width: float = 4.0  # [m], highway-env's StraightLane.DEFAULT_WIDTH

    def lane_y(self, lane: int) -> float:
        """Lateral position of a lane's centre [m]."""
        return lane * self.lane_width


class TrafficArrays:
    """The float and int tables of every row, grown on demand; rows with I.ALIVE = 0 are free."""

    def __init__(self, capacity: int = 128) -> None:
        self.f = np.zeros((capacity, N_FLOAT), dtype=np.float64)
        self.i = np.zeros((capacity, N_INT), dtype=np.int64)
        # No row below this one is free (rows are freed only by release()): free_row scans from it,
        # so filling a table of n rows costs O(n), not O(n^2).
        self._first_free = 1

    @property
    def capacity(self) -> int:
        return int(self.f.shape[0])

    def alive_rows(self) -> np.ndarray:
        """Rows in use, in row order (the ego, row 0, first)."""
        return np.flatnonzero(self.i[:, I.ALIVE])

    def free_row(self) -> int:
        """The lowest free row (the table doubles when full); row 0 is kept for the ego."""
        alive = self.i[:, I.ALIVE]
        k = getattr(self, "_first_free", 1)
        while k < len(alive):  # in short chunks: the next free row is usually the first one
            free = np.flatnonzero(alive[k : k + 64] == 0)
            if free.size:
                self._first_free = k + int(free[0])
                return self._first_free
            k += 64
        old = self.capacity
        self._first_free = old
        self.f = np.vstack([self.f, np.zeros_like(self.f)])
        self.i = np.vstack([self.i, np.zeros_like(self.i)])
        return old

    def release(self, row: int) -> None:
        """Free `row` (its values are overwritten by the next vehicle given it)."""
        self.f[row] = 0.0
        self.i[row] = 0
        if row >= 1:
            self._first_free = min(getattr(self, "_first_free", 1), row)

    def labels(self, rows: np.ndarray) -> tuple[list[str], list[str]]:
        """(vehicle classes, behaviours) of `rows`, from their codes; row 0, the ego, is "ego"."""
        classes = [CLASSES[c] for c in self.i[rows, I.VCLASS].tolist()]
        kinds = self.i[rows, I.KIND].tolist()
        return classes, ["ego" if r == 0 else KINDS[k] for r, k in zip(rows.tolist(), kinds)]


def gather(table: np.ndarray, rows: np.ndarray, columns: tuple[int, ...]) -> np.ndarray:
    """table[rows][:, columns] in one fancy index (np.ix_ costs more than the copy at 100 rows)."""
    return table[rows[:, None], np.array(columns)]
