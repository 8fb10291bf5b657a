"""The realism report's reader of NGSIM trajectory CSV files (feet to metres, a row per vehicle-frame)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.realism import Trajectories

NGSIM_SPEED_LIMIT = 65 * 0.44704  # US-101 (Hollywood Freeway) limit, 65 mph [m/s]
FEET = 0.3048  # [m]
NGSIM_CLASSES = {1: "motorcycle", 2: "auto", 3: "truck"}

NGSIM_COLUMNS = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_length", "v_Vel", "v_Class", "Lane_ID")


def _ngsim_columns(file: Path) -> dict[str, list[str]]:
    """The columns the report needs from a comma-separated NGSIM file with a header row."""
    import csv

    try:
        with open(file, newline="", encoding="utf-8-sig") as fh:
            rows = csv.reader(fh)
            header = [h.strip().lower() for h in next(rows, [])]
            missing = [c for c in NGSIM_COLUMNS if c.lower() not in header]
            if missing:
                raise PredictorError(f"{file}: column {missing[0]!r} missing (needed by the realism report)")
            wanted = list(NGSIM_COLUMNS) + (["Location"] if "location" in header else [])
            index = [header.index(c.lower()) for c in wanted]
            out: dict[str, list[str]] = {c: [] for c in wanted}
            for line, row in enumerate(rows, start=2):
                if not row:
                    continue
                if len(row) <= max(index):
                    raise PredictorError(f"{file}: line {line}: {len(row)} fields, expected {max(index) + 1}")
                for c, i in zip(wanted, index):
                    out[c].append(row[i])
    except UnicodeDecodeError:
        raise PredictorError(f"{file}: not a text file") from None
    if not out["Vehicle_ID"]:
        raise PredictorError(f"{file}: no data rows")
    return out


def from_ngsim(path: str) -> Trajectories:
    """Trajectories of an NGSIM file (feet converted to metres; Local_Y is the front bumper)."""

    file = Path(path)
    if not file.is_file():
        raise PredictorError(f"NGSIM file {file} does not exist")
    columns = _ngsim_columns(file)

    def num(name: str) -> np.ndarray:
        try:
            return np.array(columns[name], dtype=float)
        except ValueError:
            bad = next(v for v in columns[name] if not _is_number(v))
            raise PredictorError(f"{file}: column {name!r}: {bad!r} is not a number") from None

    location = np.array([c.strip() for c in columns.get("Location", [""] * len(columns["Vehicle_ID"]))])
    _, loc_code = np.unique(location, return_inverse=True)
    length = num("v_length") * FEET
    frame = num("Frame_ID").astype(np.int64)
    vehicle = num("Vehicle_ID").astype(np.int64)
    key = loc_code.astype(np.int64) * 10**12 + vehicle * 10**7 + frame
    _, keep = np.unique(key, return_index=True)  # repeated rows dropped, as load_ngsim does
    classes = np.array([NGSIM_CLASSES.get(int(c), "other") for c in num("v_Class")])
    return Trajectories(
        dt=0.1,
        speed_limit=NGSIM_SPEED_LIMIT,
        episode=loc_code[keep],
        time=frame[keep] * 0.1,
        vehicle_id=vehicle[keep],
        x=num("Local_Y")[keep] * FEET - length[keep] / 2,
        y=num("Local_X")[keep] * FEET,
        speed=num("v_Vel")[keep] * FEET,
        lane=num("Lane_ID").astype(np.int64)[keep] - 1,
        length=length[keep],
        vehicle_class=classes[keep],
        behaviour=np.full(keep.size, "ngsim"),
        crashed=np.zeros(keep.size, dtype=bool),
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
