"""Dataset benchmarks: file formats (write speed, size, read speed into pandas) and generation
throughput (rows/s, episodes/s) with 1 and 2 worker processes, measured side by side in one run.

    python benchmarks/generate_bench.py formats      # synthetic paper-sized episodes, no simulator
    python benchmarks/generate_bench.py formats --from data/paper   # a generated episode
    python benchmarks/generate_bench.py generate     # the real scenario, 1 vs 2 workers
    python benchmarks/generate_bench.py memory       # peak memory of one episode, 60 s .. 1 h long
    python benchmarks/generate_bench.py              # formats and generate
"""

from __future__ import annotations

import argparse
import io
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from roguesim import dataset


def _best(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of `repeat` calls (the least disturbed by other processes)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_formats(vehicles: int, frames: int, repeat: int, source: str | None) -> None:
    """Write/size/read figures for Parquet (several codecs) and CSV on one episode (synthetic, or
    episode 0 of the dataset in `source`)."""
    import pandas as pd

    if source:
        table = dataset.read_episode(dataset.list_episodes(source)[0])
        what = f"episode 0 of {source}"
    else:
        table = dataset.synthetic_table(n_vehicles=vehicles, frames=frames, n_rogues=min(20, vehicles))
        what = f"a synthetic episode of {vehicles} vehicles x {frames} frames"
    rows = table.num_rows
    tmp = Path(tempfile.mkdtemp(prefix="roguesim-fmt-"))
    print(f"format benchmark: {what} = {rows} rows, best of {repeat}")
    print(
        f"{'format':<22} {'MB':>7} {'B/row':>6} {'write s':>8} {'Mrows/s':>8} "
        f"{'read->pandas s':>15} {'Mrows/s':>8}"
    )
    variants: list[tuple[str, Callable[[], bytes], Callable[[Path], object]]] = []

    def parquet_variant(
        codec: str, level: int | None
    ) -> tuple[str, Callable[[], bytes], Callable[[Path], object]]:
        def enc() -> bytes:
            sink = io.BytesIO()
            opts = dict(dataset.PARQUET_OPTIONS, compression=codec, compression_level=level)
            pq.write_table(table, sink, row_group_size=dataset.ROW_GROUP_SIZE, **opts)
            return sink.getvalue()

        label = f"parquet {codec}" + (f" {level}" if level is not None else "")
        return label, enc, lambda p: pd.read_parquet(p)

    variants.append(parquet_variant("zstd", 3))
    variants.append(parquet_variant("snappy", None))
    variants.append(parquet_variant("none", None))
    variants.append(
        ("csv (pd.read_csv C)", lambda: dataset.encode_table(table, "csv"), lambda p: pd.read_csv(p))
    )
    variants.append(
        (
            "csv (pyarrow reader)",
            lambda: dataset.encode_table(table, "csv"),
            lambda p: pacsv.read_csv(p).to_pandas(),
        )
    )
    variants.append(
        (
            "csv (roguesim reader)",
            lambda: dataset.encode_table(table, "csv"),
            lambda p: dataset.read_episode_file(p, dt=0.05, episode=0).to_pandas(),
        )
    )
    variants.append(
        (
            "parquet (roguesim rdr)",
            lambda: dataset.encode_table(table, "parquet"),
            lambda p: dataset.read_episode_file(p, dt=0.05, episode=0).to_pandas(),
        )
    )
    try:
        for label, enc, read in variants:
            suffix = ".csv" if label.startswith("csv") else ".parquet"
            path = tmp / f"episode{suffix}"

            def write(path: Path = path, enc: Callable[[], bytes] = enc) -> None:
                dataset.atomic_write_bytes(path, enc())

            w = _best(write, repeat)
            size = path.stat().st_size
            r = _best(lambda read=read, path=path: read(path), repeat)
            print(
                f"{label:<22} {size / 1e6:7.2f} {size / rows:6.1f} {w:8.3f} {rows / w / 1e6:8.2f} "
                f"{r:15.3f} {rows / r / 1e6:8.2f}"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def cpu_seconds() -> float:
    """CPU seconds of this process and its reaped children (worker processes)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bench_generate(episodes: int, duration: float, rogues: int, normals: int, fmt: str) -> None:
    """Rows/s and episodes/s of `roguesim.generate.generate_dataset` with 1 and 2 workers."""
    from roguesim.generate import GenerateSettings, generate_dataset

    print(
        f"generation benchmark: {episodes} episodes of {duration:g} s, {rogues} rogues + {normals} normals, "
        f"{fmt}"
    )
    # CPU seconds (this process + its reaped workers) show the work done, whatever else the machine
    # is running; wall-clock rates show what the run got.
    print(
        f"{'workers':>7} {'wall s':>8} {'cpu s':>7} {'episodes/s':>11} {'rows/s':>9} "
        f"{'rows/cpu-s':>10} {'rows':>9}  identical"
    )
    reference: dict[str, bytes] | None = None
    # Warm-up: imports and JIT compilation would otherwise be charged to the first measured run.
    warm = Path(tempfile.mkdtemp(prefix="roguesim-warm-"))
    generate_dataset(warm, GenerateSettings(episodes=1, duration=1.0, rogues=1, normals=1), progress=False)
    shutil.rmtree(warm, ignore_errors=True)
    for workers in (1, 2):
        out = Path(tempfile.mkdtemp(prefix=f"roguesim-gen{workers}-"))
        try:
            settings = GenerateSettings(
                episodes=episodes, duration=duration, rogues=rogues, normals=normals, seed=0, fmt=fmt
            )
            cpu0 = cpu_seconds()
            t0 = time.perf_counter()
            summary = generate_dataset(out, settings, workers=workers, progress=False)
            wall = time.perf_counter() - t0
            cpu = cpu_seconds() - cpu0
            files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
            same = "-" if reference is None else str(files == reference)
            reference = reference or files
            print(
                f"{workers:>7} {wall:8.2f} {cpu:7.2f} {episodes / wall:11.3f} {summary.rows / wall:9.0f} "
                f"{summary.rows / cpu:10.0f} {summary.rows:>9}  {same}"
            )
        finally:
            shutil.rmtree(out, ignore_errors=True)


def bench_memory(durations: list[float]) -> None:
    """Peak resident memory of `roguesim generate` (one process, one episode) per episode length:
    episodes stream to disk in chunks, so the peak should not grow with the length."""
    import os
    import subprocess

    for duration in durations:
        with tempfile.TemporaryDirectory(prefix="roguesim-mem-") as tmp:
            code = (
                "import resource, sys; from roguesim.cli import main; rc = main(sys.argv[1:]); "
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr); sys.exit(rc)"
            )
            t0 = time.perf_counter()
            proc = subprocess.run(
                [
                    sys.executable,
                    "-c",
                    code,
                    "generate",
                    "--out",
                    f"{tmp}/d",
                    "--duration",
                    f"{duration:g}",
                    "--no-progress",
                ],
                capture_output=True,
                text=True,
                env=dict(os.environ, SDL_AUDIODRIVER="dummy"),
                check=True,
            )
            wall = time.perf_counter() - t0
            peak_mb = int(proc.stderr.strip().splitlines()[-1]) / 1024
            size = sum(p.stat().st_size for p in Path(tmp, "d").iterdir()) / 1e6
        print(
            f"episode of {duration:6g} s: peak RSS {peak_mb:6.0f} MB, {size:7.1f} MB on disk, {wall:6.1f} s"
        )


def main(argv: list[str] | None = None) -> int:
    """Run the chosen benchmarks and print their figures."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("which", nargs="?", choices=("formats", "generate", "memory", "all"), default="all")
    parser.add_argument(
        "--durations", default="60,300,3600", help="memory: episode lengths in seconds (comma-separated)"
    )
    parser.add_argument("--vehicles", type=int, default=101, help="formats: vehicles per frame")
    parser.add_argument("--frames", type=int, default=1201, help="formats: frames per episode")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--from",
        dest="source",
        metavar="DIR",
        help="formats: measure on episode 0 of this dataset instead of a synthetic one",
    )
    parser.add_argument("--episodes", type=int, default=6, help="generate: episodes per run")
    parser.add_argument("--duration", type=float, default=30.0, help="generate: seconds per episode")
    parser.add_argument("--rogues", type=int, default=20)
    parser.add_argument("--normals", type=int, default=80)
    parser.add_argument("--format", dest="fmt", choices=dataset.FORMATS, default="parquet")
    args = parser.parse_args(argv)
    print(f"python {sys.version.split()[0]}, pyarrow {pa.__version__}")
    if args.which in ("formats", "all"):
        bench_formats(args.vehicles, args.frames, args.repeat, args.source)
    if args.which in ("generate", "all"):
        bench_generate(args.episodes, args.duration, args.rogues, args.normals, args.fmt)
    if args.which == "memory":
        bench_memory([float(d) for d in args.durations.split(",")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
