"""Generate a rogue-traffic dataset: run `rogue-highway-v0` episodes as a pure traffic simulator
(ego on autopilot), one row per vehicle per frame, in parallel processes or on a Ray cluster.

Each episode's seed derives from the base seed and the episode index only, and every file is
encoded without timestamps, so the dataset is byte-identical whatever the worker count, backend or
number of interruptions. Workers only compute: the parent process writes every file atomically
(temporary file, then rename; the metadata file last), so a killed run leaves complete episodes and
`resume=True` finishes the rest.

The settings live in `roguesim.generate_settings`, one episode's simulation in
`roguesim.generate_episode` and the backends in `roguesim.episode_runners`; their public names are
re-exported here, so `roguesim.generate` is the one import a user needs.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roguesim import dataset
from roguesim import progress as progress_bars
from roguesim.episode import ENV_ID, make_env
from roguesim.episode_runners import BACKENDS, EpisodeRunner, Finished, check_backend, make_runner
from roguesim.errors import RoguesimError
from roguesim.generate_episode import (
    CHUNK_FRAMES,
    produce_episode,
    road_geometry,
    run_episode,
    simulate_episode,
    stream_episode,
)
from roguesim.generate_settings import (
    MAX_DURATION,
    MAX_EPISODES,
    MAX_FREQUENCY,
    MAX_VEHICLES,
    MAX_WORKERS,
    PRESETS,
    GenerateSettings,
    episode_seed,
    package_versions,
    settings_from_options,
)
from roguesim.outputs import OutputLock, check_output_directory

__all__ = [
    "BACKENDS",
    "CHUNK_FRAMES",
    "MANIFEST_FORMAT",
    "MANIFEST_NAME",
    "MAX_DURATION",
    "MAX_EPISODES",
    "MAX_FREQUENCY",
    "MAX_VEHICLES",
    "MAX_WORKERS",
    "PRESETS",
    "GenerateSettings",
    "GenerateSummary",
    "episode_seed",
    "generate_dataset",
    "manifest",
    "package_versions",
    "prepare_directory",
    "produce_episode",
    "road_geometry",
    "run_episode",
    "settings_from_options",
    "simulate_episode",
    "stream_episode",
]

MANIFEST_NAME = "_dataset.json"  # a leading "_": Parquet dataset readers skip it
MANIFEST_FORMAT = "roguesim-dataset"
# Episodes at least this many frames long get a second progress bar over frames.
LONG_EPISODE_FRAMES = 1200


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
    progress: bool | None = None,
) -> GenerateSummary:
    """Generate (or with `resume`, finish) the dataset `settings` describes in directory `out`.

    `progress`: bars on stderr; None shows them only when stderr is a terminal.
    """
    if progress is None:
        progress = progress_bars.wanted()
    start = time.perf_counter()
    settings.validate()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise RoguesimError(f"generate_dataset.workers = {workers!r}: must be an integer 1..{MAX_WORKERS}")
    check_backend(backend)
    out = check_output_directory(out, "generate_dataset.out")
    runner = make_runner(backend, out, workers)  # a missing Ray is refused before anything is created
    # Build one env in this process first: a bad config fails here, with one line, before any file.
    make_env(settings.env_overrides()).close()
    if out.is_dir() and (out / MANIFEST_NAME).exists() and not resume:
        prepare_directory(out, settings, resume)  # refuses, before the lock creates anything
    with OutputLock(out, directory=True), runner:
        return _generate(out, settings, runner, resume, progress, start)


def _generate(
    out: Path, settings: GenerateSettings, runner: EpisodeRunner, resume: bool, progress: bool, start: float
) -> GenerateSummary:
    prepare_directory(out, settings, resume)
    todo = [i for i in range(settings.episodes) if not (resume and _verified_complete(out, i, settings.fmt))]
    skipped = settings.episodes - len(todo)
    for index in todo:
        # An episode about to be (re)written is not complete: drop any stale metadata first, so an
        # interruption cannot leave old metadata beside new data.
        dataset.metadata_path(out, index).unlink(missing_ok=True)
    totals = {"rows": 0, "bytes": 0}
    with _Progress(settings, len(todo), skipped, progress, frames=runner.reports_frames) as bar:

        def write(episode: Finished) -> None:
            if isinstance(episode, dataset.StreamedEpisode):
                dataset.commit_streamed_episode(out, episode)
            else:
                dataset.write_encoded_episode(out, episode)
            totals["rows"] += episode.rows
            totals["bytes"] += episode.data_bytes
            bar.episode_done()

        runner.run(settings, todo, write, bar.frames)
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
