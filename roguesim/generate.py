"""Generate a rogue-traffic dataset: run `rogue-highway-v0` episodes as a pure traffic simulator
(ego on autopilot), one row per vehicle per frame, in parallel processes or on a Ray cluster.

Each episode's seed derives from the base seed and the episode index only, and every file is
encoded without timestamps, so the dataset is byte-identical whatever the worker count, backend or
number of interruptions. Workers only compute: the parent process writes every file atomically
(temporary file, then rename; the metadata file last), so a killed run leaves complete episodes and
`resume=True` finishes the rest.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import math
import multiprocessing
import os
import platform
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from roguesim import dataset, dataset_schema
from roguesim.episode import ENV_ID, make_env, run_steps
from roguesim.errors import RoguesimError
from roguesim.outputs import OutputLock, check_output_directory

MANIFEST_NAME = "_dataset.json"  # a leading "_": Parquet dataset readers skip it
MANIFEST_FORMAT = "roguesim-dataset"
BACKENDS = ("local", "ray")
PRESETS: dict[str, dict[str, Any]] = {
    # The paper's synthetic set: 20 rogue vehicles, one minute, 20 Hz.
    "paper": {"rogues": 20, "duration": 60.0, "frequency": 20},
}
# Bounds on the work one run may ask for, checked before anything starts.
MAX_EPISODES = 100_000
MAX_DURATION = 3600.0  # [s] simulated per episode
MAX_VEHICLES = 1000  # rogue, and normal, vehicles per episode
MAX_FREQUENCY = 1000  # [Hz]
MAX_WORKERS = 512
# Frames simulated per chunk of rows handed to the writer: memory holds one chunk, not the episode.
CHUNK_FRAMES = 1200
# Episodes at least this many frames long get a second progress bar over frames.
LONG_EPISODE_FRAMES = 1200
_VERSIONED_PACKAGES = ("numpy", "gymnasium", "highway-env", "pyarrow", "roguesim")
# Snapshot fields copied into the table as they are; episode, frame and time are added here.
_SNAPSHOT_FIELDS = tuple(n for n in dataset.COLUMN_NAMES if n not in ("episode", "frame", "time"))


@dataclass(frozen=True)
class GenerateSettings:
    """What a dataset is made of; equal settings give byte-identical datasets."""

    episodes: int = 1
    duration: float = 60.0  # [s] simulated per episode
    rogues: int = 20
    normals: int = 80
    seed: int = 0
    fmt: str = "parquet"
    frequency: int = 20  # [Hz] simulation and sampling frequency
    env_config: Mapping[str, Any] = field(default_factory=dict)  # further rogue-highway-v0 keys

    def __post_init__(self) -> None:
        # 60 and 60.0 must give the same bytes (JSON writes them differently).
        if isinstance(self.duration, (int, np.integer)) and not isinstance(self.duration, bool):
            object.__setattr__(self, "duration", float(self.duration))

    def validate(self) -> None:
        """Raise RoguesimError naming the first bad setting (`GenerateSettings.NAME = value: why`)."""

        def need(ok: bool, name: str, value: Any, why: str) -> None:
            if not ok:
                raise RoguesimError(f"GenerateSettings.{name} = {value!r}: {why}")

        for name in ("episodes", "rogues", "normals", "seed", "frequency"):
            value = getattr(self, name)
            need(
                isinstance(value, (int, np.integer)) and not isinstance(value, bool),
                name,
                value,
                "expected an integer",
            )
        need(1 <= self.episodes <= MAX_EPISODES, "episodes", self.episodes, f"must be 1..{MAX_EPISODES}")
        need(0 <= self.rogues <= MAX_VEHICLES, "rogues", self.rogues, f"must be 0..{MAX_VEHICLES}")
        need(0 <= self.normals <= MAX_VEHICLES, "normals", self.normals, f"must be 0..{MAX_VEHICLES}")
        need(
            self.rogues + self.normals >= 1,
            "rogues",
            self.rogues,
            "an episode needs at least one rogue or normal vehicle",
        )
        need(0 <= self.seed < 2**63, "seed", self.seed, "must be in [0, 2**63)")
        need(
            1 <= self.frequency <= MAX_FREQUENCY,
            "frequency",
            self.frequency,
            f"must be 1..{MAX_FREQUENCY} Hz",
        )
        need(
            isinstance(self.duration, (int, float))
            and not isinstance(self.duration, bool)
            and math.isfinite(self.duration)
            and 0 < self.duration <= MAX_DURATION,
            "duration",
            self.duration,
            f"must be a positive number of seconds, at most {MAX_DURATION:g}",
        )
        steps = self.duration * self.frequency
        need(
            abs(steps - round(steps)) < 1e-9,
            "duration",
            self.duration,
            f"must be a whole number of {1 / self.frequency:g} s frames at {self.frequency} Hz",
        )
        need(self.fmt in dataset.FORMATS, "fmt", self.fmt, f"choose one of {', '.join(dataset.FORMATS)}")
        reserved = sorted(set(self.env_config) & set(self._base_config()))
        need(
            not reserved,
            f"env_config[{reserved[0]!r}]" if reserved else "env_config",
            self.env_config,
            "is set by the generator's own settings",
        )

    @property
    def steps(self) -> int:
        """Simulation steps per episode (frames = steps + 1, counting the state after reset)."""
        return int(round(self.duration * self.frequency))

    @property
    def dt(self) -> float:
        """Seconds between frames."""
        return 1.0 / self.frequency

    def _base_config(self) -> dict[str, Any]:
        return {
            "duration": self.duration,
            "rogue_vehicles_count": self.rogues,
            "normal_vehicles_count": self.normals,
            "simulation_frequency": self.frequency,
            "policy_frequency": self.frequency,
            # A pure traffic simulator: the ego drives like the others and a crash ends nothing.
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            # The data is the traffic itself; live MNN look-aheads would only cost time.
            "prediction": False,
        }

    def env_overrides(self) -> dict[str, Any]:
        """The config handed to gym.make: the generator's keys plus `env_config`."""
        config = _plain(dict(self.env_config))
        config.update(self._base_config())
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in dataset.json."""
        d = dataclasses.asdict(self)
        d["env_config"] = _plain(dict(self.env_config))
        return _plain(d)


def settings_from_options(
    episodes: int | None = None,
    duration: float | None = None,
    rogues: int | None = None,
    normals: int | None = None,
    seed: int | None = None,
    fmt: str | None = None,
    preset: str | None = None,
    frequency: int | None = None,
) -> GenerateSettings:
    """Settings from command-line style options: a preset fills what is not given explicitly."""
    values: dict[str, Any] = {}
    if preset is not None:
        if preset not in PRESETS:
            raise RoguesimError(
                f"settings_from_options.preset = {preset!r}: unknown; choose one of {', '.join(PRESETS)}"
            )
        values.update(PRESETS[preset])
    given = {
        "episodes": episodes,
        "duration": duration,
        "rogues": rogues,
        "normals": normals,
        "seed": seed,
        "fmt": fmt,
        "frequency": frequency,
    }
    values.update({k: v for k, v in given.items() if v is not None})
    settings = GenerateSettings(**values)
    settings.validate()
    return settings


def episode_seed(base_seed: int, index: int) -> int:
    """The seed of episode `index`: a function of the base seed and the index only."""
    # SeedSequence mixes both numbers, so neighbouring base seeds do not share episodes.
    state = np.random.SeedSequence([int(base_seed), int(index)]).generate_state(2, np.uint32)
    return ((int(state[1]) << 32) | int(state[0])) >> 1


def _plain(value: Any) -> Any:
    """A JSON-safe copy: containers become dicts/lists, NumPy scalars Python numbers, classes names."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else repr(v)
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    # Never repr(): it may contain a memory address, which would make the metadata differ per run.
    return f"<{type(value).__module__}.{type(value).__qualname__}>"


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages that shape the data, and a hash of the scenario's source."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in _VERSIONED_PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    versions["envs-source-sha256"] = _source_digest()
    return versions


def _source_digest() -> str:
    """SHA-256 over the envs package's and this module's source files.

    A version number does not change while the scenario is being edited; this does, so --resume
    refuses to mix episodes simulated by different code."""
    from roguesim import dataset_schema, dataset_write, envs, episode

    here = [Path(m.__file__) for m in (dataset, dataset_schema, dataset_write, episode)]
    files = sorted(Path(envs.__file__).parent.glob("*.py")) + [Path(__file__), *here]
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


# ---------------------------------------------------------------------------------- one episode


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
        columns = row_fields(floats, ints, group, codes=True)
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
        config = _plain(env.unwrapped.config)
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


# --------------------------------------------------------------------------------- the dataset


@dataclass(frozen=True)
class GenerateSummary:
    """What a generate run did."""

    directory: Path
    episodes: int  # in the dataset
    written: int  # written by this run
    skipped: int  # complete already (resume)
    rows: int  # written by this run
    bytes: int  # of the data files written by this run
    seconds: float


def manifest(settings: GenerateSettings) -> dict[str, Any]:
    """The dataset-level description stored in dataset.json (no timestamps: byte-identical reruns)."""
    return {
        "format": MANIFEST_FORMAT,
        "format_version": dataset.FORMAT_VERSION,
        "env_id": ENV_ID,
        "settings": settings.to_dict(),
        "episode_files": (
            f"episode_NNNNNN.{settings.fmt} + _episode_NNNNNN.json, N = 0..{settings.episodes - 1}"
        ),
        "versions": package_versions(),
        "columns": dataset.column_docs(),
        "units": dataset.units(),
        "coordinate_frame": dataset.COORDINATE_FRAME,
    }


def _check_manifest(path: Path, expected: dict[str, Any]) -> None:
    found = dataset.read_json_object(path, "dataset manifest")
    if found.get("format") != MANIFEST_FORMAT:
        raise RoguesimError(f"{path}: not a roguesim dataset manifest")
    for section in ("settings", "versions"):
        old, new = found.get(section, {}), expected[section]
        if not isinstance(old, dict):
            raise RoguesimError(f"{path}: key {section!r} must be a JSON object")
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                what = "setting" if section == "settings" else "package version"
                raise RoguesimError(
                    f"{path}: {what} {key!r} was {old.get(key)!r}, now {new.get(key)!r}; resuming would "
                    f"mix different data (use the original settings or a new generate_dataset.out directory)"
                )


def prepare_directory(out: Path, settings: GenerateSettings, resume: bool) -> None:
    """Create `out` and its manifest, or check them when resuming; RoguesimError on a clash."""
    if out.exists() and not out.is_dir():
        raise RoguesimError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST_NAME
    expected = manifest(settings)
    existing = sorted(p.name for p in out.glob("*episode_*"))
    if manifest_path.exists():
        if not resume:
            raise RoguesimError(
                f"{out}: already holds a dataset; set generate_dataset.resume to finish it, or choose "
                f"an empty generate_dataset.out directory"
            )
        _check_manifest(manifest_path, expected)
    elif existing:
        raise RoguesimError(
            f"{out}: holds episode files ({existing[0]}) but no {MANIFEST_NAME}; "
            f"choose an empty generate_dataset.out directory"
        )
    dataset.remove_stale_temporaries(out)
    dataset.atomic_write_bytes(manifest_path, dataset.encode_metadata(expected))


def _verified_complete(out: Path, index: int, fmt: str) -> bool:
    """Complete, and the data file's bytes hash to what its metadata recorded."""
    if not dataset.episode_is_complete(out, index, fmt):
        return False
    try:
        meta = dataset.read_metadata(dataset.metadata_path(out, index))
    except RoguesimError:
        return False
    digest = hashlib.sha256(dataset.data_path(out, index, fmt).read_bytes()).hexdigest()
    return digest == meta["data_sha256"]


def generate_dataset(
    out: str | os.PathLike[str],
    settings: GenerateSettings,
    workers: int = 1,
    backend: str = "local",
    resume: bool = False,
    progress: bool = True,
) -> GenerateSummary:
    """Generate (or with `resume`, finish) the dataset `settings` describes in directory `out`."""
    start = time.perf_counter()
    settings.validate()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise RoguesimError(f"generate_dataset.workers = {workers!r}: must be an integer 1..{MAX_WORKERS}")
    if backend not in BACKENDS:
        raise RoguesimError(
            f"generate_dataset.backend = {backend!r}: unknown; choose one of {', '.join(BACKENDS)}"
        )
    out = check_output_directory(out, "generate_dataset.out")
    if backend == "ray":
        _import_ray()  # a missing Ray is refused before anything is created
    # Build one env in this process first: a bad config fails here, with one line, before any file.
    make_env(settings.env_overrides()).close()
    if out.is_dir() and (out / MANIFEST_NAME).exists() and not resume:
        prepare_directory(out, settings, resume)  # refuses, before the lock creates anything
    with OutputLock(out, directory=True):
        if backend == "ray":
            with _ray_session(workers) as ray:
                return _generate(out, settings, workers, ray, resume, progress, start)
        return _generate(out, settings, workers, None, resume, progress, start)


def _generate(
    out: Path, settings: GenerateSettings, workers: int, ray: Any, resume: bool, progress: bool, start: float
) -> GenerateSummary:
    prepare_directory(out, settings, resume)
    todo = [i for i in range(settings.episodes) if not (resume and _verified_complete(out, i, settings.fmt))]
    skipped = settings.episodes - len(todo)
    for index in todo:
        # An episode about to be (re)written is not complete: drop any stale metadata first, so an
        # interruption cannot leave old metadata beside new data.
        dataset.metadata_path(out, index).unlink(missing_ok=True)
    totals = {"rows": 0, "bytes": 0}

    def write(episode: dataset.EncodedEpisode | dataset.StreamedEpisode) -> None:
        if isinstance(episode, dataset.StreamedEpisode):
            dataset.commit_streamed_episode(out, episode)
        else:
            dataset.write_encoded_episode(out, episode)
        totals["rows"] += episode.rows
        totals["bytes"] += episode.data_bytes

    # Ray tasks report no frames, so only the local backend gets the frame bar.
    with _Progress(settings, len(todo), skipped, progress, frames=ray is None) as bar:
        if ray is not None and todo:
            _run_ray(ray, settings, todo, workers, write, bar)
        elif workers == 1 or len(todo) <= 1:
            for index in todo:
                write(stream_episode(out, settings, index, bar.frames))
                bar.episode_done()
        else:
            _run_pool(out, settings, todo, workers, write, bar)
    return GenerateSummary(
        directory=out,
        episodes=settings.episodes,
        written=len(todo),
        skipped=skipped,
        rows=totals["rows"],
        bytes=totals["bytes"],
        seconds=time.perf_counter() - start,
    )


class _Progress:
    """tqdm bars over episodes and, for long episodes, over frames; silent when disabled."""

    def __init__(self, settings: GenerateSettings, todo: int, done: int, enabled: bool, frames: bool) -> None:
        self.enabled = enabled
        self.episodes = None
        self.frame_bar = None
        if not enabled:
            return
        from tqdm import tqdm

        self.episodes = tqdm(
            total=todo + done, initial=done, unit="episode", desc="episodes", dynamic_ncols=True
        )
        if frames and settings.steps >= LONG_EPISODE_FRAMES and todo:
            self.frame_bar = tqdm(
                total=todo * settings.steps, unit="frame", desc="frames", dynamic_ncols=True, leave=False
            )

    def frames(self, n: int) -> None:
        """Count `n` more simulated frames."""
        if self.frame_bar is not None:
            self.frame_bar.update(n)

    def episode_done(self) -> None:
        """Count one more episode written."""
        if self.episodes is not None:
            self.episodes.update(1)

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        for bar in (self.frame_bar, self.episodes):
            if bar is not None:
                bar.close()


# ----------------------------------------------------------------------------- process pool

_frame_counter: Any = None


def _worker_init(counter: Any) -> None:
    """Runs in each pool worker: Ctrl-C is the parent's to handle, and die with the parent."""
    global _frame_counter
    _frame_counter = counter
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            # PR_SET_PDEATHSIG = 1: a worker whose parent was killed (SIGKILL) is killed too.
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
        if os.getppid() == 1:
            os._exit(1)


def _count_frames(n: int) -> None:
    with _frame_counter.get_lock():
        _frame_counter.value += n


def _pool_task(args: tuple[Path, GenerateSettings, int]) -> dataset.StreamedEpisode:
    out, settings, index = args
    return stream_episode(out, settings, index, _count_frames)


def _pool_context() -> multiprocessing.context.BaseContext:
    # fork starts workers without re-importing the main module (spawn would re-run an unguarded
    # `python -m roguesim` entry point); spawn where fork is not available.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _run_pool(
    out: Path,
    settings: GenerateSettings,
    todo: Sequence[int],
    workers: int,
    write: Callable[[dataset.StreamedEpisode], None],
    bar: _Progress,
) -> None:
    ctx = _pool_context()
    counter = ctx.Value("q", 0)
    pool = ctx.Pool(min(workers, len(todo)), initializer=_worker_init, initargs=(counter,))
    shown = 0
    try:
        results: Iterator[dataset.StreamedEpisode] = pool.imap_unordered(
            _pool_task, [(out, settings, i) for i in todo], chunksize=1
        )
        remaining = len(todo)
        while remaining:
            try:
                episode = results.next(timeout=0.25)  # type: ignore[call-arg]
            except multiprocessing.TimeoutError:
                episode = None
            value = counter.value
            bar.frames(value - shown)
            shown = value
            if episode is not None:
                write(episode)
                bar.episode_done()
                remaining -= 1
        pool.close()
    except BaseException:
        # Interrupted or failed: stop every worker now, then drop the data files they were still
        # streaming (their processes are gone); nothing complete is touched.
        pool.terminate()
        pool.join()
        dataset.remove_stale_temporaries(out)
        raise
    finally:
        pool.join()


# ------------------------------------------------------------------------------------------ Ray


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise RoguesimError(
            "generate_dataset.backend = 'ray' needs Ray, which is not installed: pip install 'roguesim[ray]' "
            "(or pip install 'ray>=2.9,<3')"
        ) from None
    return ray


@contextlib.contextmanager
def _ray_session(workers: int) -> Iterator[Any]:
    """Ray, connected: an existing ray.init() is used as it is; otherwise join the cluster named
    by RAY_ADDRESS, or start a local one with `workers` CPUs, and shut it down afterwards."""
    ray = _import_ray()
    if ray.is_initialized():
        yield ray
        return
    address = os.environ.get("RAY_ADDRESS")
    try:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the cluster at RAY_ADDRESS={address!r}" if address else "a local Ray cluster"
        raise RoguesimError(f"cannot start or join {where}: {' '.join(str(exc).split())[:200]}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _run_ray(
    ray: Any,
    settings: GenerateSettings,
    todo: Sequence[int],
    workers: int,
    write: Callable[[dataset.EncodedEpisode], None],
    bar: _Progress,
) -> None:
    """Episodes as Ray tasks; results come back to this process, which writes them (no shared disk)."""
    task = ray.remote(num_cpus=1, max_retries=2)(produce_episode)
    # Keep a bounded number of episodes in flight so finished ones do not pile up in the object store.
    in_flight = max(workers, int(ray.cluster_resources().get("CPU", workers))) * 2
    queue = list(todo)
    pending: list[Any] = []
    try:
        while queue or pending:
            while queue and len(pending) < in_flight:
                pending.append(task.remote(settings, queue.pop(0)))
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for ref in done:
                write(ray.get(ref))
                bar.episode_done()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
