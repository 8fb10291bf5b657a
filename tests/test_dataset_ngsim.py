"""The NGSIM-layout export, read back by this project's own NGSIM loader."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from roguesim import dataset
from roguesim.errors import RoguesimError
from roguesim.generate import GenerateSettings, generate_dataset
from roguesim.ngsim_export import FEET_PER_METRE, FRAME_BLOCK, NGSIM_COLUMNS, VEHICLE_BLOCK, export_ngsim
from roguesim.predictor.ngsim import load_ngsim

SETTINGS = GenerateSettings(episodes=2, duration=3.0, rogues=4, normals=4, seed=21)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("ngsim")
    data = root / "data"
    generate_dataset(data, SETTINGS, progress=False)
    out = root / "export.csv"
    result = export_ngsim(data, out)
    assert result.episodes == 2 and result.vehicles == 2 * 9 and result.rows == 2 * 9 * 31
    return data, out


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_layout_and_units(exported):
    data, out = exported
    rows = _rows(out)
    assert list(rows[0]) == list(NGSIM_COLUMNS)
    table = dataset.read_dataset(data).to_pandas()
    first = table[(table.episode == 1) & (table.frame == 4) & (table.vehicle_id == 3)].iloc[0]
    row = next(
        r
        for r in rows
        if int(r["Vehicle_ID"]) == VEHICLE_BLOCK + 3 + 1 and int(r["Frame_ID"]) == FRAME_BLOCK + 3
    )  # 10 Hz frame 2 = 20 Hz frame 4, +1; Vehicle_ID = episode * block + vehicle_id + 1
    assert int(row["Global_Time"]) == (FRAME_BLOCK + 3) * 100  # ms
    assert float(row["v_Vel"]) == pytest.approx(first.speed * FEET_PER_METRE, rel=1e-12)
    assert float(row["v_length"]) == pytest.approx(first.length / 0.3048, rel=1e-12)
    front_x = first.x + first.length / 2 * np.cos(first.heading)
    assert float(row["Local_Y"]) == pytest.approx(front_x / 0.3048, rel=1e-12)
    assert int(row["Lane_ID"]) == first.lane + 1
    assert int(row["Total_Frames"]) == 31
    lead = int(row["Preceding"])
    assert lead == (VEHICLE_BLOCK + first.leader_id + 1 if first.leader_id >= 0 else 0)
    assert int(row["v_Class"]) in (1, 2, 3)
    for r in rows:
        if int(r["Preceding"]) and float(r["v_Vel"]) > 0:
            assert float(r["Time_Headway"]) == pytest.approx(float(r["Space_Headway"]) / float(r["v_Vel"]))
        if not int(r["Preceding"]):
            assert float(r["Space_Headway"]) == 0.0


PORTAL_HEADER = (
    "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_length,v_Width,"
    "v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,Direction,Movement,Preceding,"
    "Following,Space_Headway,Time_Headway,Location"
)


def test_the_header_is_the_portal_s_25_columns_as_spelled_there(exported):
    _, out = exported
    with open(out) as fh:
        header = fh.readline().rstrip("\n")
    assert header == PORTAL_HEADER and len(header.split(",")) == 25
    rows = _rows(out)
    assert {r["Location"] for r in rows} == {"roguesim"}
    assert {r["Movement"] for r in rows} == {"1"}
    assert all(r[c] == "0" for r in rows for c in ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction"))


def test_a_pandas_loader_written_for_the_portal_reads_the_export_bit_for_bit(exported):
    import pandas as pd

    from roguesim.ngsim_export import episode_ngsim_table

    data, out = exported
    # As a user's loader for the portal's files would read it: by the portal's names and dtypes.
    frame = pd.read_csv(
        out, usecols=["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_length", "v_Vel", "Location"]
    )
    assert frame.dtypes["Vehicle_ID"] == np.int64 and frame.dtypes["Local_Y"] == np.float64
    written = pd.concat(
        [
            episode_ngsim_table(dataset.read_episode(info), info).to_pandas()
            for info in dataset.list_episodes(data)
        ]
    )
    for name in ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_length", "v_Vel"):
        # Every float survives the CSV text exactly (shortest round-trip digits).
        assert np.array_equal(frame[name].to_numpy(), written[name].to_numpy()), name


def test_episodes_sit_in_separate_frame_blocks(exported):
    _, out = exported
    rows = _rows(out)
    frames = {0: set(), 1: set()}
    for r in rows:
        frames[(int(r["Vehicle_ID"]) - 1) // VEHICLE_BLOCK].add(int(r["Frame_ID"]))
    assert frames[0] == set(range(1, 32))
    assert frames[1] == set(range(FRAME_BLOCK + 1, FRAME_BLOCK + 32))


def test_read_back_by_the_ngsim_loader(exported):
    data, out = exported
    loaded = load_ngsim(out, min_duration=1.0)
    assert loaded.skipped_short == 0 and loaded.duplicate_rows == 0
    assert len(loaded.tracks) == 18 and loaded.vehicles == 18
    table = dataset.read_dataset(data).to_pandas()
    table = table[table.frame % 2 == 0]
    for track in loaded.tracks:
        assert track.dt == pytest.approx(0.1)
        episode, vid = divmod(track.meta["vehicle_id"] - 1, VEHICLE_BLOCK)
        rows = table[(table.episode == episode) & (table.vehicle_id == vid)].sort_values("frame")
        half = rows.length.to_numpy() / 2
        heading = rows.heading.to_numpy()
        front = np.column_stack([rows.x + half * np.cos(heading), rows.y + half * np.sin(heading) + 2.0])
        # Loader frame: x = Local_Y, y = Local_X (measured from the left road edge at y = -2 m).
        np.testing.assert_allclose(track.positions, front, rtol=0, atol=1e-9)
        assert track.key.endswith(f":veh={episode * VEHICLE_BLOCK + vid + 1}:part=0")


def test_rogue_only_export(exported, tmp_path):
    data, _ = exported
    result = export_ngsim(data, tmp_path / "rogues.csv", rogue_only=True)
    assert result.vehicles == 2 * 4
    assert len(load_ngsim(tmp_path / "rogues.csv", min_duration=1.0).tracks) == 8


def test_export_is_deterministic(exported, tmp_path):
    data, out = exported
    export_ngsim(data, tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_bytes() == out.read_bytes()


def test_no_exported_vehicle_gets_ngsim_s_no_vehicle_id(exported):
    _, out = exported
    rows = _rows(out)
    ego_rows = [r for r in rows if int(r["Vehicle_ID"]) == 1]  # episode 0's ego (vehicle_id 0)
    assert ego_rows and all(int(r["Vehicle_ID"]) > 0 for r in rows)
    followed = {int(r["Following"]) for r in rows} | {int(r["Preceding"]) for r in rows}
    assert 1 in followed  # the ego is someone's leader or follower, by its own id, not "none"


def test_export_errors(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    with pytest.raises(RoguesimError, match="no dataset episodes"):
        export_ngsim(data, tmp_path / "x.csv")
    dataset.write_episode(data, 0, dataset.synthetic_table(frames=4, dt=0.03), {"seed": 0, "dt": 0.03})
    with pytest.raises(RoguesimError, match=r"dt 0.03 s does not divide NGSIM's 0.1 s frame"):
        export_ngsim(data, tmp_path / "x.csv")
    with pytest.raises(RoguesimError, match="is a directory"):
        export_ngsim(data, tmp_path)
    with pytest.raises(RoguesimError, match="no such directory"):
        export_ngsim(data, tmp_path / "absent" / "x.csv")
    with pytest.raises(RoguesimError, match="export_ngsim.out = .*: is an input of this command"):
        export_ngsim(data, data / "x.csv")  # inside the dataset: Parquet readers of DIR would trip on it
