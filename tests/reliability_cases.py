"""The bad-input cases of test_reliability_cli: per case, a command line (reading the files of
reliability_inputs), what its one stderr line must say and what it must not leave behind."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Case:
    """One command line, what its single stderr line must contain, and what it must not create."""

    name: str
    argv: tuple[str, ...]
    expect: tuple[str, ...]
    creates: tuple[str, ...] = ()  # output paths (relative to the case directory) that must not appear
    refuse: tuple[str, ...] = field(default=("Traceback",))  # substrings the line must not contain


def _weights(name: str, file: str, *expect: str, refuse: tuple[str, ...] = ("Traceback",)) -> Case:
    return Case(
        f"weights-{name}",
        ("evaluate", "--weights", f"{{d}}/{file}", "--ngsim", "{d}/good.csv", "--plot", "{out}/plot.png"),
        (file, *expect),
        ("plot.png",),
        refuse,
    )


def _ngsim(name: str, file: str, *expect: str, extra: tuple[str, ...] = ()) -> Case:
    return Case(
        f"ngsim-{name}",
        (
            "train",
            "--ngsim",
            f"{{d}}/{file}",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            *extra,
        ),
        expect,
        ("w.npz",),
    )


def _data(name: str, directory: str, *expect: str) -> Case:
    return Case(
        f"dataset-{name}",
        ("train", "--data", f"{{d}}/{directory}", "--out", "{out}/w.npz", "--epochs", "1", "--no-progress"),
        expect,
        ("w.npz",),
    )


def _generate(name: str, *flags: str, expect: tuple[str, ...]) -> Case:
    return Case(
        f"config-{name}", ("generate", "--out", "{out}/data", "--no-progress", *flags), expect, ("data",)
    )


def _render(name: str, *flags: str, expect: tuple[str, ...]) -> Case:
    return Case(
        f"render-{name}",
        ("render", "--out", "{out}/clip.mp4", "--no-progress", "--seconds", "1", "--size", "320x80", *flags),
        expect,
        ("clip.mp4",),
    )


CASES = [
    # Weights: truncated, not a weights file at all, wrong shapes, NaN/inf, coefficients outside
    # [0, 1], a newer format version.
    _weights("truncated", "w-truncated.npz", "not a readable .npz file"),
    _weights(
        "picture", "w-picture.npz", "not a readable .npz file", "zip archive", refuse=("Traceback", "pickle")
    ),
    _weights("random-bytes", "w-random.npz", "not a readable .npz file", refuse=("Traceback", "pickle")),
    _weights("bare-array", "w-array.npy", "not a readable .npz file"),
    _weights("wrong-shape", "w-shape.npz", "array 'W_h' has shape (4, 2), expected (3, 2)"),
    _weights("nan", "w-nan.npz", "array 'W_i' has a non-finite value nan"),
    _weights("inf", "w-inf.npz", "array 'F_h' has a non-finite value -inf"),
    _weights("alpha-outside", "w-alpha.npz", "alpha_h[1] = 1.5 is outside [0, 1]"),
    _weights("beta-outside", "w-beta.npz", "beta[0] = -0.25 is outside [0, 1]"),
    _weights("newer-version", "w-version.npz", "format version 7 is not supported"),
    Case(
        "weights-unknown-name",
        ("evaluate", "--weights", "nonexistent", "--ngsim", "{d}/good.csv"),
        ("no packaged weights named 'nonexistent'",),
    ),
    _weights("absent-file", "absent.npz", "does not exist"),
    _render(
        "weights-nan",
        "--weights",
        "{d}/w-nan.npz",
        expect=("prediction.weights", "w-nan.npz", "non-finite value nan"),
    ),
    _render(
        "weights-picture", "--weights", "{d}/w-picture.npz", expect=("prediction.weights", "w-picture.npz")
    ),
    # NGSIM files: missing columns, non-numeric values, NaN, empty, no rows, not text, too short.
    _ngsim("missing-column", "ngsim-no-local-y.csv", "ngsim-no-local-y.csv", "missing column 'Local_Y'"),
    _ngsim(
        "non-numeric",
        "ngsim-text.csv",
        "ngsim-text.csv",
        "line 7",
        "column 'Local_Y'",
        "'abc' is not a number",
    ),
    _ngsim("nan", "ngsim-nan.csv", "ngsim-nan.csv", "line 9", "column 'Local_X'", "'nan' is not finite"),
    _ngsim("empty-file", "ngsim-empty.csv", "ngsim-empty.csv", "empty file"),
    _ngsim("header-only", "ngsim-header-only.csv", "ngsim-header-only.csv", "no data rows"),
    _ngsim("binary", "ngsim-binary.csv", "ngsim-binary.csv", "not a text file"),
    _ngsim("absent", "absent.csv", "absent.csv", "does not exist"),
    _ngsim(
        "all-too-short",
        "short.csv",
        "short.csv",
        "no track is at least 8 s long",
        "8 shorter track parts skipped",
        extra=("--min-duration", "8"),
    ),
    Case(
        "ngsim-too-short-for-a-window",
        ("evaluate", "--weights", "{d}/w-good.npz", "--ngsim", "{d}/short.csv", "--min-duration", "0"),
        ("no track spans 3 s + 5 s",),
    ),
    # Dataset directories and files.
    _data("empty-directory", "ds-empty", "ds-empty", "no dataset episodes"),
    _data("directory-without-datasets", "ds-other-files", "ds-other-files", "no dataset episodes"),
    _data("not-a-directory", "good.csv", "good.csv", "not a directory"),
    _data("missing-column", "ds-missing-column", "episode_000000.csv", "missing column 'y'"),
    _data("non-numeric", "ds-text", "episode_000000.csv", "column 'x'", "'abc' is not a number"),
    _data("nan", "ds-nan", "episode_000000.csv", "column 'y'", "is not finite"),
    _data("unsorted-frames", "ds-unsorted", "episode_000000.csv", "not sorted"),
    _data("duplicate-frames", "ds-duplicate", "episode_000000.csv", "duplicate row"),
    _data("empty-data-file", "ds-empty-file", "episode_000000.csv", "empty file"),
    _data("truncated-parquet", "ds-truncated", "episode_000000.parquet", "not a readable Parquet file"),
    _data("newer-format", "ds-newer", "_episode_000000.json", "format_version 2 is newer"),
    _data("no-rogue-tracks", "ds-no-rogues", "ds-no-rogues", "no rogue vehicle tracks"),
    _data(
        "edited-value", "ds-edited", "episode_000000.csv", "SHA-256 differs", "changed after it was written"
    ),
    _data("cut-file", "ds-cut", "episode_000000.parquet", "bytes, but _episode_000000.json records"),
    _data(
        "removed-row", "ds-removed-row", "episode_000000.csv", "rows, but _episode_000000.json records 1200"
    ),
    _data("deeply-nested-metadata", "ds-deep-json", "_episode_000000.json", "nested deeper than 32 levels"),
    Case(
        "dataset-too-short-for-a-window",
        ("evaluate", "--weights", "{d}/w-20hz.npz", "--data", "{d}/ds-short"),
        ("no track spans 3 s + 5 s",),
    ),
    # Configuration through generate's and render's flags.
    _generate(
        "rogues-beyond-capacity",
        "--rogues",
        "500",
        "--duration",
        "1",
        expect=("'rogue_vehicles_count'", "500 rogue", "at most 332 vehicles"),
    ),
    _generate("negative-normals", "--normals", "-1", expect=("normals = -1", "0..1000")),
    _generate("negative-rogues", "--rogues", "-2", expect=("rogues = -2", "0..1000")),
    _generate("zero-episodes", "--episodes", "0", expect=("episodes = 0",)),
    _generate("zero-duration", "--duration", "0", expect=("duration = 0.0", "positive")),
    _generate("no-vehicles", "--rogues", "0", "--normals", "0", expect=("rogues = 0", "at least one")),
    _generate(
        "duration-off-the-frame-grid",
        "--duration",
        "0.01",
        expect=("duration = 0.01", "whole number of 0.05 s frames at 20 Hz"),
    ),
    _generate("not-an-integer", "--episodes", "abc", expect=("--episodes", "invalid int value: 'abc'")),
    _generate("zero-workers", "--workers", "0", "--duration", "1", expect=("workers = 0",)),
    _render("zero-seconds", "--seconds", "0", expect=("--seconds = 0",)),
    # Unbounded or meaningless numbers from flags: one line naming the flag and the limit, before any work.
    _generate(
        "a-billion-episodes", "--episodes", "1000000000", expect=("--episodes = 1000000000", "1..100000")
    ),
    _generate("an-hour-and-more", "--duration", "3600.05", expect=("--duration = 3600.05", "at most 3600")),
    _generate("nan-duration", "--duration", "nan", expect=("--duration = nan",)),
    _generate("inf-duration", "--duration", "inf", expect=("--duration = inf",)),
    _generate("negative-seed", "--seed", "-1", expect=("--seed = -1", "[0, 2**63)")),
    _generate("huge-seed", "--seed", str(2**64), expect=("--seed = 18446744073709551616",)),
    _generate("too-many-vehicles", "--normals", "100000", expect=("--normals = 100000", "0..1000")),
    _generate("too-many-workers", "--workers", "100000", expect=("--workers = 100000", "1..512")),
    _render("nan-seconds", "--seconds", "nan", expect=("--seconds = nan",)),
    _render("inf-start", "--start", "inf", expect=("--start = inf",)),
    _render("day-long-clip", "--seconds", "1e9", expect=("--seconds = 1000000000.0", "86400")),
    _render("negative-seed", "--seed", "-5", expect=("--seed = -5",)),
    _render("nan-zoom", "--zoom", "nan", expect=("--zoom = nan",)),
    _render("zero-zoom", "--zoom", "0", expect=("--zoom = 0",)),
    _render("huge-size", "--size", "100000x100000", expect=("--size", "100000x100000")),
    # Outputs: never one of the inputs, always somewhere writable, checked before the work.
    Case(
        "render-out-is-the-data",
        ("render", "--data", "{d}/ds-short", "--out", "{d}/ds-short/episode_000000.mp4", "--no-progress"),
        ("--out", "is an input of this command"),
    ),
    _render("out-is-a-directory", "--out", "{d}", expect=("--out", "is a directory")),
    Case(
        "demo-out-is-a-directory",
        ("demo", "--out", "{d}", "--no-progress"),
        ("--out", "is a directory"),
    ),
    Case(
        "generate-ngsim-inside-the-dataset",
        (
            "generate",
            "--out",
            "{out}/data",
            "--duration",
            "1",
            "--ngsim",
            "{out}/data/x.csv",
            "--no-progress",
        ),
        ("--ngsim", "is an input of this command"),
        ("data",),
    ),
    Case(
        "generate-ngsim-unwritable",
        (
            "generate",
            "--out",
            "{out}/data",
            "--duration",
            "1",
            "--ngsim",
            "{d}/good.csv/x.csv",
            "--no-progress",
        ),
        ("--ngsim", "good.csv is a file"),
        ("data",),
    ),
    _render(
        "unknown-weights",
        "--weights",
        "nope",
        expect=("'prediction.weights'", "no packaged weights named 'nope'"),
    ),
    _render("unknown-rogue", "--follow", "rogue:99999", "--weights", "ngsim", expect=("rogue:99999",)),
    _render("bad-size", "--size", "big", expect=("--size", "'big'")),
    Case(
        "reproduce-absent-ngsim",
        ("reproduce", "--out", "{out}/r", "--quick", "--ngsim", "{d}/absent.csv"),
        ("absent.csv", "does not exist"),
        ("r",),
    ),
    Case(
        "reproduce-zero-workers",
        ("reproduce", "--out", "{out}/r", "--quick", "--workers", "0"),
        ("workers = 0",),
        ("r",),
    ),
    # Paths the file system refuses.
    Case(
        "generate-out-under-a-file",
        ("generate", "--out", "{d}/good.csv/data", "--duration", "1", "--no-progress"),
        ("--out", "good.csv is a file"),
    ),
    Case(
        "render-out-under-a-file",
        (
            "render",
            "--out",
            "{d}/good.csv/clip.mp4",
            "--seconds",
            "1",
            "--size",
            "320x80",
            "--weights",
            "ngsim",
            "--no-progress",
        ),
        ("good.csv",),
    ),
    Case("unknown-command", ("frobnicate",), ("invalid choice: 'frobnicate'",)),
    # stats: options of simulated episodes are refused with a file, not ignored; bounds named.
    Case(
        "stats-seed-with-ngsim",
        ("stats", "--ngsim", "{d}/good.csv", "--seed", "3"),
        ("--seed: only with --episodes",),
    ),
    Case(
        "stats-rogues-off-with-ngsim",
        ("stats", "--ngsim", "{d}/good.csv", "--rogues-off"),
        ("--rogues-off: only with",),
    ),
    Case(
        "stats-huge-episodes",
        ("stats", "--episodes", "1000000000"),
        ("--episodes 1000000000: expected 1..1000",),
    ),
    Case(
        "stats-huge-duration",
        ("stats", "--episodes", "1", "--duration", "1e9"),
        ("expected a number of seconds in (0, 3600]",),
    ),
]
# Good input the loaders repair, with what they report.
OK_CASES = [
    Case(
        "ngsim-duplicates-dropped-with-a-count",
        (
            "train",
            "--ngsim",
            "{d}/duplicates.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("850 rows, 50 duplicate rows dropped",),
    ),
    Case(
        "ngsim-unsorted",
        (
            "train",
            "--ngsim",
            "{d}/unsorted.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("8 tracks from 8 vehicles",),
    ),
    Case(
        "ngsim-sorted",
        (
            "train",
            "--ngsim",
            "{d}/good.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("8 tracks from 8 vehicles",),
    ),
    Case(
        "ngsim-short-parts-skipped-with-a-count",
        (
            "train",
            "--ngsim",
            "{d}/mixed.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--min-duration",
            "8",
        ),
        ("8 tracks from 8 vehicles", "6 track parts under 8 s skipped"),
    ),
]


# Evaluation skips tracks too short for one 3 s + 5 s window and says how many.
EVAL_CASES = [
    Case(
        "evaluate-short-tracks-counted",
        (
            "evaluate",
            "--weights",
            "{d}/w-good.npz",
            "--ngsim",
            "{d}/mixed.csv",
            "--min-duration",
            "0",
            "--test-fraction",
            "1",
            "--allow-overlap",
        ),
        ("from 8 vehicles", "6 tracks shorter than 8 s skipped"),
    ),
    Case(
        "evaluate-short-dataset-tracks-counted",
        ("evaluate", "--weights", "{d}/w-20hz.npz", "--data", "{d}/ds-mixed", "--json", "--all-vehicles"),
        ('"skipped_short_tracks": 6',),
    ),
]
