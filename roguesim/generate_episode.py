"""One generated episode: simulate it, gather its rows chunk by chunk in dataset order, and hand
them to a writer (streamed to disk, or encoded in memory for backends without a shared disk)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from roguesim import dataset, dataset_schema
from roguesim.episode import ENV_ID, make_env, run_steps
from roguesim.errors import RoguesimError
from roguesim.generate_settings import GenerateSettings, episode_seed, json_plain, package_versions

# Frames simulated per chunk of rows handed to the writer: memory holds one chunk, not the episode.
CHUNK_FRAMES = 1200
# Snapshot fields copied into the table as they are; episode, frame and time are added here.
_SNAPSHOT_FIELDS = tuple(n for n in dataset.COLUMN_NAMES if n not in ("episode", "frame", "time"))


def road_geometry(env: Any) -> dict[str, Any]:
    """Lane centres and widths of the episode's straight road (for exports that need road edges)."""
    road = env.unwrapped.road
    lanes = []
    for lane in road.network.lanes_list():
        start = np.asarray(getattr(lane, "start", (0.0, 0.0)), dtype=float)
        lanes.append({"y": float(start[1]), "width": float(lane.width_at(0.0))})
    lanes.sort(key=lambda item: item["y"])
    if not lanes:
        return {"lanes": []}
    return {
        "lanes": lanes,
        "left_edge_y": lanes[0]["y"] - lanes[0]["width"] / 2,
        "right_edge_y": lanes[-1]["y"] + lanes[-1]["width"] / 2,
    }


def _snapshot_columns(snap: Any, source: str) -> dict[str, np.ndarray]:
    cols = {}
    for name in _SNAPSHOT_FIELDS:
        try:
            cols[name] = np.asarray(getattr(snap, name))
        except AttributeError:
            raise RoguesimError(f"{source}: traffic snapshot has no field {name!r}") from None
    return cols


class _EpisodeSummary:
    """What the metadata says about an episode's rows, gathered chunk by chunk."""

    def __init__(self) -> None:
        self.vehicles: set[int] = set()
        self.rogues: set[int] = set()
        self.behaviour_rows: dict[str, int] = {}
        self.rows = 0

    def add(self, columns: Mapping[str, np.ndarray]) -> None:
        ids = columns["vehicle_id"]
        rogue = columns["is_rogue"].astype(bool)
        self.vehicles.update(np.unique(ids).tolist())
        self.rogues.update(np.unique(ids[rogue]).tolist())
        behaviour = columns["behaviour"]
        names, codes = dataset_schema.label_codes(
            behaviour[rogue] if isinstance(behaviour, dataset_schema.Labels) else np.asarray(behaviour)[rogue]
        )
        for name, n in zip(names, np.bincount(codes, minlength=len(names)).tolist()):
            self.behaviour_rows[name] = self.behaviour_rows.get(name, 0) + int(n)
        self.rows += len(ids)


class _Frames:
    """The frames of the chunk being filled: the road's raw rows, turned into columns a whole chunk
    at a time (envs.snapshot.row_fields), or (road None) one traffic snapshot per frame."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.road = env.unwrapped.road
        self.items: list = []

    def __len__(self) -> int:
        return len(self.items)

    def record(self) -> None:
        """Keep the current frame."""
        from roguesim import envs
        from roguesim.envs.snapshot import gather_rows

        if self.road is not None:
            floats, ints = gather_rows(self.road)
            order = np.argsort(ints[:, 0], kind="stable")  # by vehicle_id: the chunk needs no sort
            self.items.append((floats[order], ints[order]))
        else:
            self.items.append(_snapshot_columns(envs.traffic_snapshot(self.env), ENV_ID))

    def take(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(snapshot columns of every kept frame, rows per frame); the chunk starts empty again."""
        from roguesim.envs.snapshot import CLASS_NAMES, KIND_NAMES, row_fields

        items, self.items = self.items, []
        counts = np.array(
            [len(item[0]) if self.road is not None else len(item["vehicle_id"]) for item in items]
        )
        if self.road is None:
            return {name: np.concatenate([f[name] for f in items]) for name in _SNAPSHOT_FIELDS}, counts
        group = np.repeat(np.arange(len(items)), counts)
        floats = np.concatenate([f for f, _ in items])
        ints = np.concatenate([i for _, i in items])
        columns: dict[str, Any] = row_fields(floats, ints, group, codes=True)  # two become Labels
        columns["vehicle_class"] = dataset_schema.Labels(columns["vehicle_class"], CLASS_NAMES)
        columns["behaviour"] = dataset_schema.Labels(columns["behaviour"], KIND_NAMES)
        return columns, counts


def _chunk_columns(
    columns: dict[str, np.ndarray], counts: np.ndarray, first: int, settings: GenerateSettings, index: int
) -> dict:
    """Rows of frames first..first+len(counts)-1 in the dataset order (frame, vehicle_id)."""
    frame = np.repeat(np.arange(first, first + len(counts), dtype=np.int32), counts)
    # One stable order for every frame, whatever order the road keeps its vehicles in (frames
    # recorded in that order already skip the sort).
    ids = columns["vehicle_id"]
    if not ((frame[1:] > frame[:-1]) | (ids[1:] > ids[:-1])).all():
        order = np.lexsort((ids, frame))
        columns = {name: values[order] for name, values in columns.items()}
        frame = frame[order]
    columns["frame"] = frame
    # frame / f is the double nearest the true time, so it does not drift like a running sum.
    columns["time"] = frame / float(settings.frequency)
    columns["episode"] = np.full(frame.shape, index, dtype=np.int32)
    return columns


def simulate_episode(
    settings: GenerateSettings,
    index: int,
    emit: Callable[[pa.Table], None],
    on_frames: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Simulate episode `index`, handing its rows to `emit` in chunks of CHUNK_FRAMES frames (in
    order: frame, then vehicle_id); returns the episode's metadata. Memory holds one chunk."""
    seed = episode_seed(settings.seed, index)
    summary = _EpisodeSummary()
    first = 0

    def flush() -> None:
        nonlocal first
        if len(per_frame):
            frames = len(per_frame)
            columns = _chunk_columns(*per_frame.take(), first, settings, index)
            summary.add(columns)
            emit(dataset.table_from_columns(columns))
            first += frames

    env = make_env(settings.env_overrides(), seed=seed)
    try:
        per_frame = _Frames(env)
        per_frame.record()
        stopped_early = None
        reported = 0
        for step in run_steps(env, settings.steps, observe=False):
            per_frame.record()
            if len(per_frame) >= CHUNK_FRAMES:
                flush()
            if on_frames is not None and step.index - reported >= 100:
                on_frames(step.index - reported)
                reported = step.index
            if step.terminated or (step.truncated and step.index < settings.steps):
                stopped_early = "terminated" if step.terminated else "truncated"
        frames = first + len(per_frame)
        flush()
        if on_frames is not None and frames - 1 > reported:
            on_frames(frames - 1 - reported)
        config = json_plain(env.unwrapped.config)
        road = road_geometry(env)
    finally:
        env.close()
    return {
        "seed": seed,
        "dt": settings.dt,
        "frequency_hz": settings.frequency,
        "duration_s": settings.duration,
        "frames": int(frames),
        "vehicles": len(summary.vehicles),
        "rogue_vehicles": len(summary.rogues),
        "rogue_rows_by_behaviour": dict(sorted(summary.behaviour_rows.items())),
        "stopped_early": stopped_early,
        "env_id": ENV_ID,
        "config": config,
        "road": road,
        "versions": package_versions(),
        "generator": {
            "base_seed": settings.seed,
            "episode_seed_rule": "s = numpy.random.SeedSequence([base_seed, episode]).generate_state(2, "
            "numpy.uint32); seed = ((s[1] << 32) | s[0]) >> 1",
            "settings": settings.to_dict(),
        },
    }


def run_episode(
    settings: GenerateSettings, index: int, on_frames: Callable[[int], None] | None = None
) -> tuple[pa.Table, dict[str, Any]]:
    """Simulate episode `index` and return its whole table (sorted by frame, vehicle_id) and metadata."""
    chunks: list[pa.Table] = []
    metadata = simulate_episode(settings, index, chunks.append, on_frames)
    return pa.concat_tables(chunks), metadata


def produce_episode(
    settings: GenerateSettings, index: int, on_frames: Callable[[int], None] | None = None
) -> dataset.EncodedEpisode:
    """Simulate and encode episode `index` in memory (bytes of the data file and the metadata file).

    For backends without a shared disk (Ray): the same bytes as `stream_episode` (same chunks),
    through a private temporary directory."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="roguesim-episode-") as tmp:
        streamed = stream_episode(Path(tmp), settings, index, on_frames)
        data = streamed.data_tmp.read_bytes()
    return dataset.EncodedEpisode(index, settings.fmt, data, streamed.metadata, streamed.rows)


def stream_episode(
    out: Path, settings: GenerateSettings, index: int, on_frames: Callable[[int], None] | None = None
) -> dataset.StreamedEpisode:
    """Simulate episode `index`, writing its data file chunk by chunk to a hidden temporary in `out`.

    Memory stays bounded however long the episode; the caller renames the temporary into place
    with `dataset.commit_streamed_episode` (data, then the metadata that marks it complete)."""
    with dataset.ChunkedEpisodeWriter(dataset.data_path(out, index, settings.fmt), settings.fmt) as writer:
        metadata = simulate_episode(settings, index, writer.write, on_frames)
    return writer.finish(index, metadata)
