"""The realism report's view of an NGSIM file: its rows as Trajectories (read by predictor.ngsim)."""

from __future__ import annotations

import numpy as np

from roguesim.predictor.ngsim import read_ngsim_rows
from roguesim.realism import Trajectories

NGSIM_SPEED_LIMIT = 65 * 0.44704  # US-101 (Hollywood Freeway) limit, 65 mph [m/s]
NGSIM_CLASSES = {1: "motorcycle", 2: "auto", 3: "truck"}
# Columns the report reads beyond the positions (speeds, classes and lanes are what it measures).
NGSIM_REPORT_COLUMNS = ("v_length", "v_Vel", "v_Class", "Lane_ID")  # the portal's spellings


def from_ngsim(path: str) -> Trajectories:
    """Trajectories of an NGSIM file (metres; x the vehicle's centre, Local_Y being its front bumper)."""
    read = read_ngsim_rows(path, required=NGSIM_REPORT_COLUMNS, purpose="the realism report")
    cols = read.cols
    length = cols["length"]
    classes = np.array([NGSIM_CLASSES.get(int(c), "other") for c in cols["vclass"]])
    return Trajectories(
        dt=0.1,
        speed_limit=NGSIM_SPEED_LIMIT,
        episode=read.loc_code.astype(np.int64),
        time=cols["frame"] * 0.1,
        vehicle_id=cols["vehicle"],
        x=read.positions[:, 0] - length / 2,
        y=read.positions[:, 1],
        speed=cols["speed"],
        lane=cols["lane"] - 1,
        length=length,
        vehicle_class=classes,
        behaviour=np.full(len(length), "ngsim"),
        crashed=np.zeros(len(length), dtype=bool),
    )
