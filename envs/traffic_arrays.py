"""The array engine's traffic state: one row per vehicle, a float table and an int table.

Row 0 is the ego. Columns are named by the module constants below (`F_*` index the float table,
`I_*` the int table); the compiled kernels (`envs.traffic_kernels`) and the NumPy reference
(`tests/traffic_oracle.py`, the test oracle) read and write the same layout, so it is defined here once.
Rows are reused: a recycled vehicle takes the row of the one it replaces (with a new vehicle_id).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roguesim.envs.config import VEHICLE_CLASSES

# ----- float columns --------------------------------------------------------------------------------
F_X, F_Y, F_HEADING, F_SPEED = 0, 1, 2, 3
F_ACC, F_STEER = 4, 5  # last applied (clipped) acceleration [m/s2] and steering [rad]
F_LENGTH, F_WIDTH, F_DIAG = 6, 7, 8
F_V0, F_VMAX = 9, 10  # desired speed, speed limiter [m/s]
F_A, F_B, F_ACC_MAX, F_BRAKE_MAX = 11, 12, 13, 14  # IDM a, IDM b (> 0), clip bounds [m/s2]
F_T, F_S0 = 15, 16  # IDM time gap [s], jam distance [m]
F_POLITE, F_BIAS, F_ATH, F_SAFE_B, F_RIGHT_LOOK = 17, 18, 19, 20, 21  # MOBIL
F_LC_DELAY, F_LC_DUR = 22, 23  # [s] between lane-change decisions; lateral move duration
F_N1_AMP, F_N1_W, F_N1_PH, F_N2_AMP, F_N2_W, F_N2_PH = 24, 25, 26, 27, 28, 29  # lateral sinusoids
F_CLOCK, F_TIMER = 30, 31  # [s] driver's clock; time since the last lane-change decision
F_MOVE_START, F_MOVE_FROM, F_MOVE_DUR = 32, 33, 34  # the running lateral move
F_LATE_B = 35  # tailgating: braking a late approach is planned with [m/s2]; 0 for IDM's s*
F_CUT_RATE, F_CUT_CLEAR, F_CUT_TGAP, F_CUT_DUR, F_CUT_NEXT = 36, 37, 38, 39, 40
F_IMPACT_X, F_IMPACT_Y = 41, 42  # pending collision push [m], applied at the next integration
N_FLOAT = 43

# ----- int columns -----------------------------------------------------------------------------------
I_ALIVE, I_VID, I_KIND, I_VCLASS = 0, 1, 2, 3
I_HEAVY, I_HUMAN, I_EXTERNAL = 4, 5, 6  # EXTERNAL: stepped by highway-env (the ego), only mirrored
I_LANE, I_TARGET, I_MOVE_LANE = 7, 8, 9
I_CRASHED, I_CUTTING, I_IMPACT = 10, 11, 12
I_SEED, I_DRAWS = 13, 14  # the vehicle's counter-based random stream (cut-in waits)
N_INT = 15

# Behaviour codes (I_KIND); the ego is "normal" when on autopilot.
KINDS: tuple[str, ...] = ("normal", "zigzag", "cutin", "speeding", "tailgating")
KIND_CODE = {name: k for k, name in enumerate(KINDS)}
CLASSES: tuple[str, ...] = tuple(VEHICLE_CLASSES)  # class codes (I_VCLASS) to names
K_CUTIN = KIND_CODE["cutin"]

# Columns of one cut-in event written by the decision kernel.
E_ROW, E_FROM, E_TO, E_GAP_FRONT, E_GAP_REAR, E_FOLLOWER, E_BRAKING = 0, 1, 2, 3, 4, 5, 6
N_EVENT = 7


@dataclass(frozen=True)
class RoadGeometry:
    """The straight road the kernels drive on: parallel lanes along +x, lane 0 at y = 0."""

    lanes: int
    lane_width: float = 4.0  # [m], highway-env's StraightLane.DEFAULT_WIDTH

    def lane_y(self, lane: int) -> float:
        """Lateral position of a lane's centre [m]."""
        return lane * self.lane_width


class TrafficArrays:
    """The float and int tables of every row, grown on demand; rows with I_ALIVE = 0 are free."""

    def __init__(self, capacity: int = 128) -> None:
        self.f = np.zeros((capacity, N_FLOAT), dtype=np.float64)
        self.i = np.zeros((capacity, N_INT), dtype=np.int64)

    @property
    def capacity(self) -> int:
        return int(self.f.shape[0])

    def alive_rows(self) -> np.ndarray:
        """Rows in use, in row order (the ego, row 0, first)."""
        return np.flatnonzero(self.i[:, I_ALIVE])

    def free_row(self) -> int:
        """A free row (the table doubles when full); row 0 is kept for the ego."""
        free = np.flatnonzero(self.i[1:, I_ALIVE] == 0)
        if free.size:
            return int(free[0]) + 1
        old = self.capacity
        self.f = np.vstack([self.f, np.zeros_like(self.f)])
        self.i = np.vstack([self.i, np.zeros_like(self.i)])
        return old

    def release(self, row: int) -> None:
        """Free `row` (its values are overwritten by the next vehicle given it)."""
        self.f[row] = 0.0
        self.i[row] = 0

    def labels(self, rows: np.ndarray) -> tuple[list[str], list[str]]:
        """(vehicle classes, behaviours) of `rows`, from their codes; row 0, the ego, is "ego"."""
        classes = [CLASSES[c] for c in self.i[rows, I_VCLASS].tolist()]
        kinds = self.i[rows, I_KIND].tolist()
        return classes, ["ego" if r == 0 else KINDS[k] for r, k in zip(rows.tolist(), kinds)]


def gather(table: np.ndarray, rows: np.ndarray, columns: tuple[int, ...]) -> np.ndarray:
    """table[rows][:, columns] in one fancy index (np.ix_ costs more than the copy at 100 rows)."""
    return table[rows[:, None], np.array(columns)]
