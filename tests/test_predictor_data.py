"""Track container, the NGSIM loader on small files the tests write, windows and the split."""

import numpy as np
import pytest
from conftest import NGSIM_SAMPLE

from roguesim.predictor import PredictorError, Track
from roguesim.predictor.ngsim import FEET, load_ngsim
from roguesim.predictor.windows import make_windows, split_by_vehicle

HEADER = (
    "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,"
    "v_length,v_Width,v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,"
    "Direction,Movement,Preceding,Following,Space_Headway,Time_Headway,Location"
)


def row(vehicle, frame, local_x, local_y, location="us-101"):
    fields = (
        [
            vehicle,
            frame,
            0,
            1118867000000 + 100 * frame,
            local_x,
            local_y,
            local_x,
            local_y,
            15.0,
            6.0,
            2,
            30.0,
            0.0,
            2,
        ]
        + [0] * 10
        + [location]
    )
    return ",".join(str(f) for f in fields)


def write(path, rows, header=HEADER):
    path.write_text("\n".join(([header] if header else []) + rows) + "\n")
    return path


def vehicle_rows(vehicle, frames, x0=6.0, speed_ft=5.0):
    return [row(vehicle, f, x0 + 0.1 * i, 100.0 + speed_ft * i) for i, f in enumerate(frames)]


def test_loader_converts_units_axes_and_splits_on_frame_jumps(tmp_path):
    rows = (
        vehicle_rows(7, range(200000, 200090))  # 90 frames: one track
        + vehicle_rows(3, list(range(10, 100)) + list(range(300000, 300085)))  # jump: 2 parts
        + vehicle_rows(9, range(50, 60))
    )  # 10 frames: too short
    rng = np.random.default_rng(0)
    rows = [rows[i] for i in rng.permutation(len(rows))]  # the loader must sort
    rows += vehicle_rows(7, range(200000, 200003))  # exact duplicates of three rows
    data = load_ngsim(write(tmp_path / "mini.csv", rows))
    assert [t.key for t in data.tracks] == [
        "mini.csv:veh=3:part=0",
        "mini.csv:veh=3:part=1",
        "mini.csv:veh=7:part=0",
    ]
    assert (data.rows, data.duplicate_rows, data.skipped_short, data.vehicles) == (278, 3, 1, 2)
    t = data.tracks[2]
    assert len(t) == 90 and t.dt == pytest.approx(0.1)
    # x along the road = Local_Y, y across = Local_X, both feet -> metres.
    np.testing.assert_allclose(t.positions[0], [100.0 * FEET, 6.0 * FEET])
    np.testing.assert_allclose(t.differences()[0], [5.0 * FEET, 0.1 * FEET])
    assert t.meta["vehicle"] == "mini.csv:veh=7" and t.meta["first_frame"] == 200000
    assert data.tracks[1].t0 == pytest.approx(30000.0)
    assert data.tracks[0].vehicle == data.tracks[1].vehicle
    assert len(data.sha256) == 64


def test_loader_reads_headerless_txt_and_filters_location(tmp_path):
    lines = []
    for i in range(85):  # the original NGSIM .txt: whitespace separated, 18 columns, no header
        lines.append(f"5 {1000 + i} 85 0 {12.0 + 0.01 * i} {50.0 + 4.0 * i} 0 0 15 6 2 30 0 3 0 0 0.0 0.0")
    data = load_ngsim(write(tmp_path / "trajectories.txt", lines, header=None))
    assert [t.key for t in data.tracks] == ["trajectories.txt:veh=5:part=0"]
    np.testing.assert_allclose(data.tracks[0].positions[-1], [(50.0 + 4.0 * 84) * FEET, (12.0 + 0.84) * FEET])
    rows = vehicle_rows(1, range(85)) + [row(1, f, 3.0, 10.0 + f, "i-80") for f in range(85)]
    both = load_ngsim(write(tmp_path / "two.csv", rows))
    assert sorted(t.key for t in both.tracks) == [
        "two.csv:loc=i-80:veh=1:part=0",
        "two.csv:loc=us-101:veh=1:part=0",
    ]
    only = load_ngsim(tmp_path / "two.csv", location="i-80")
    assert [t.key for t in only.tracks] == ["two.csv:veh=1:part=0"]
    with pytest.raises(PredictorError, match="column 'Location' has no value 'lankershim'"):
        load_ngsim(tmp_path / "two.csv", location="lankershim")


@pytest.mark.parametrize(
    "rows, header, message",
    [
        ([], HEADER, "no data rows"),
        (["1,2,3"], "Vehicle_ID,Frame_ID,Local_X", "missing column 'Local_Y'"),
        (
            [row(1, 1, 2.0, 3.0).replace(",3.0,", ",abc,", 1)],
            HEADER,
            r"line 2: column 'Local_Y' value 'abc' is not a number",
        ),
        (
            [row(1, 1, 2.0, 3.0), row(1, 2, "nan", 3.0)],
            HEADER,
            r"line 3: column 'Local_X' value 'nan' is not finite",
        ),
        ([row(1, 1.5, 2.0, 3.0)], HEADER, r"line 2: column 'Frame_ID' value '1.5' is not an integer"),
        (["1,2"], HEADER, r"line 2: 2 fields"),
    ],
)
def test_loader_refusals_name_file_line_column_value(tmp_path, rows, header, message):
    path = write(tmp_path / "bad.csv", rows, header=header)
    with pytest.raises(PredictorError, match=message) as info:
        load_ngsim(path)
    assert "bad.csv" in str(info.value)


def test_loader_refuses_missing_empty_and_all_short(tmp_path):
    with pytest.raises(PredictorError, match="does not exist"):
        load_ngsim(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(PredictorError, match="empty file"):
        load_ngsim(tmp_path / "empty.csv")
    path = write(tmp_path / "short.csv", vehicle_rows(1, range(20)) + vehicle_rows(2, range(30)))
    with pytest.raises(PredictorError, match=r"no track is at least 8 s long \(2 shorter"):
        load_ngsim(path)
    assert len(load_ngsim(path, min_duration=2.0).tracks) == 2


# The project's NGSIM dev sample lies beside the repository (never inside it); skipped elsewhere.
DEV_SAMPLE = NGSIM_SAMPLE  # beside the repository in development; tests using it skip without it


@pytest.mark.skipif(not DEV_SAMPLE.is_file(), reason="NGSIM dev sample not beside the repository")
def test_reads_the_shared_dev_sample():
    data = load_ngsim(DEV_SAMPLE)
    assert data.rows == 26792 and data.duplicate_rows == 0
    assert len(data.tracks) + data.skipped_short >= 373
    assert min(len(t) for t in data.tracks) >= 80


def test_track_validation():
    with pytest.raises(PredictorError, match=r"positions shape \(4, 3\)"):
        Track("k", np.zeros((4, 3)), 0.1)
    with pytest.raises(PredictorError, match="non-finite"):
        Track("k", np.full((4, 2), np.nan), 0.1)
    with pytest.raises(PredictorError, match="dt = 0"):
        Track("k", np.zeros((4, 2)), 0)
    t = Track("k", np.zeros((30, 2)), 0.1, t0=2.0)
    assert t.duration == pytest.approx(3.0) and t.times[-1] == pytest.approx(4.9)


def line_track(key, n, dt=0.1, vehicle=None):
    pos = np.column_stack([np.arange(n) * 2.0, np.zeros(n)])
    return Track(key, pos, dt, meta={"vehicle": vehicle or key})


def test_windows_layout_and_counts():
    w = make_windows([line_track("a", 80), line_track("b", 79), line_track("c", 85)])
    assert len(w) == 1 + 6  # 80 samples give one window, 79 none, 85 six
    assert w.history.shape == (7, 30, 2) and w.future.shape == (7, 50, 2)
    np.testing.assert_array_equal(w.history[0, :, 0], np.arange(30) * 2.0)
    np.testing.assert_array_equal(w.future[0, :, 0], np.arange(30, 80) * 2.0)
    np.testing.assert_array_equal(w.track_index, [0, 2, 2, 2, 2, 2, 2])
    assert w.vehicles == ["a", "c"]
    fast = make_windows([line_track("d", 160, dt=0.05)])  # 20 Hz: 60 + 100 samples
    assert fast.history.shape == (1, 60, 2) and fast.future.shape == (1, 100, 2)
    with pytest.raises(PredictorError, match="no track spans"):
        make_windows([line_track("e", 50)])
    with pytest.raises(PredictorError, match="whole number"):
        make_windows([line_track("f", 100, dt=0.07)])


def test_split_is_by_vehicle_and_deterministic():
    tracks = [line_track(f"v{i}:part={p}", 5, vehicle=f"v{i}") for i in range(20) for p in (0, 1)]
    train, test = split_by_vehicle(tracks, 0.25, seed=3)
    train_v, test_v = {t.vehicle for t in train}, {t.vehicle for t in test}
    assert len(test_v) == 5 and not train_v & test_v and len(train) + len(test) == 40
    again = split_by_vehicle(tracks, 0.25, seed=3)[1]
    assert [t.key for t in again] == [t.key for t in test]
    assert {t.vehicle for t in split_by_vehicle(tracks, 0.25, seed=4)[1]} != test_v
    assert split_by_vehicle(tracks, 1.0, 0)[0] == []
    assert len(split_by_vehicle(tracks, 0.001, 0)[1]) == 2  # at least one vehicle held out
    with pytest.raises(PredictorError, match="test fraction 1.5"):
        split_by_vehicle(tracks, 1.5, 0)


def test_blank_first_lines_are_not_an_empty_file_and_line_numbers_count_them(tmp_path):
    rows = vehicle_rows(7, range(0, 90))
    path = tmp_path / "blank.csv"
    path.write_text("\n\n" + HEADER + "\n" + "\n".join(rows) + "\n")
    data = load_ngsim(path)
    assert len(data.tracks) == 1 and len(data.tracks[0]) == 90
    rows[5] = rows[5].replace(",6.5,", ",abc,", 1)  # Local_X of the 6th data row (line 2 + 1 + 6)
    path.write_text("\n\n" + HEADER + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(PredictorError, match=r"line 9: column 'Local_X' value 'abc' is not a number"):
        load_ngsim(path)


def test_fast_csv_reader_gives_the_same_tracks_as_the_line_reader(tmp_path, monkeypatch):
    from roguesim.predictor import ngsim

    rows = vehicle_rows(7, range(0, 90)) + vehicle_rows(3, range(40, 130), x0=18.0, speed_ft=4.0)
    path = write(tmp_path / "two.csv", rows)
    fast = load_ngsim(path)
    monkeypatch.setattr(ngsim, "_read_columns_arrow", lambda *args: None)
    slow = load_ngsim(path)
    assert [t.key for t in fast.tracks] == [t.key for t in slow.tracks]
    for a, b in zip(fast.tracks, slow.tracks):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.context, b.context)


def _spans_track(key, t0, n=90, dt=0.1):
    pos = np.column_stack([np.arange(n) * 2.0, np.zeros(n)])
    return Track(key, pos, dt, t0=t0, meta={"vehicle": key})


def test_split_by_window_keeps_training_out_of_the_test_time_spans():
    from roguesim.predictor.windows import recording_windows, split_by_window

    # Three separate recording spans (hours apart), two tracks each; one long track bridges nothing.
    tracks = [_spans_track(f"w{w}:v{i}", w * 3600.0 + i * 2.0) for w in range(6) for i in range(2)]
    assert recording_windows(tracks) == [w for w in range(6) for _ in range(2)]
    train, test = split_by_window(tracks, 1 / 3, seed=0)
    test_windows = {t.key.split(":")[0] for t in test}
    assert len(test_windows) == 2 and len(test) == 4 and len(train) == 8
    assert not test_windows & {t.key.split(":")[0] for t in train}
    # One continuous recording: cut into 5 equal spans; tracks overlapping a test span never train.
    one = [_spans_track(f"v{i}", i * 5.0) for i in range(40)]
    train, test = split_by_window(one, 0.2, seed=1)
    lo = min(t.t0 for t in test)
    hi = max(t.t0 + (len(t) - 1) * t.dt for t in test)
    assert test and train
    assert all(t.t0 + (len(t) - 1) * t.dt < lo or t.t0 > hi for t in train)
    # Four separate recordings 10,000 s apart: cut into 5 equal spans, one of them empty; the held-out
    # span is always one that holds tracks (it was drawn among all 5 and could be the empty one).
    four = [_spans_track(f"w{w}:v{i}", w * 10_000.0 + i * 2.0) for w in range(4) for i in range(3)]
    for seed in range(8):
        train, test = split_by_window(four, 0.25, seed=seed)
        assert len(test) == 3 and len(train) == 9, seed
    with pytest.raises(PredictorError, match="test fraction"):
        split_by_window(one, 0.0, seed=0)
