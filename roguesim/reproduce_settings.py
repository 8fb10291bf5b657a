"""What `roguesim reproduce` makes: the datasets (as `generate` options), every weights file's
training settings and split (the paper/horizon networks and the sequence MNN), and the online
check's length and seed."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from roguesim.predictor.seqmnn import FitSettings
from roguesim.predictor.seqtrain import SeqSettings
from roguesim.predictor.train import TrainSettings

# Datasets: name -> `generate` options (GenerateSettings via settings_from_options).
# Base seeds: paper 0, large 1, held-out 1000.
DATASETS: dict[str, dict[str, Any]] = {
    "paper": {"preset": "paper", "episodes": 1, "seed": 0},
    "large": {"preset": "paper", "episodes": 16, "seed": 1},
    "heldout": {"preset": "paper", "episodes": 5, "seed": 1000},
}
# --quick: short episodes with few vehicles (a window needs 8 s of track).
_QUICK = {"duration": 12, "rogues": 4, "normals": 12}
QUICK_DATASETS: dict[str, dict[str, Any]] = {
    "paper": {"preset": "paper", "episodes": 1, "seed": 0, **_QUICK},
    "large": {"preset": "paper", "episodes": 2, "seed": 1, **_QUICK},
    "heldout": {"preset": "paper", "episodes": 1, "seed": 1000, **_QUICK},
}
TRAINING_SETS = ("paper", "large")
HELDOUT_SET = "heldout"

# Every training setting spelled out, so a later change of the defaults cannot change what these
# steps produce. The project's default schedule (measured on the validation episodes, see
# docs/results.md): per-axis scaling, metric hidden error, interleaved epochs.
DEFAULT_TRAIN = TrainSettings(
    model="paper",
    schedule="interleaved",
    epochs=1000,
    eta=3e-05,
    eta_mem=0.1,
    hidden=6,
    normalise="axis",
    hidden_error="metric",
    activation_factor=10.0,
    warmup=10,
    init_scale=0.1,
    seed=0,
    eta_schedule="constant",
)
# The horizon network with traffic context (docs/mnn.md), as measured in docs/results.md.
HORIZON_TRAIN = TrainSettings(
    model="horizon",
    context=("lead_dv", "lead_inv_gap", "lead_closing", "ahead_dv"),
    horizon_s=5.0,
    horizon_every_s=0.1,
    schedule="interleaved",
    epochs=20,
    eta=1e-4,
    eta_mem=0.01,
    eta_schedule="linear",
    hidden=16,
    normalise="axis",
    hidden_error="metric",
    activation_factor=10.0,
    warmup=10,
    init_scale=0.1,
    seed=0,
)
# On the large synthetic set (389 rogue tracks of ~60 s) 10 epochs are as many updates as NGSIM's
# 20 many times over; more did not help on the validation episodes.
HORIZON_SYNTHETIC_TRAIN = dataclasses.replace(HORIZON_TRAIN, epochs=10)
# The paper's protocol: raw metres, eta = eta' = 4e-6, 100,000 epochs, vehicles outermost.
PAPER_TRAIN = dataclasses.replace(
    DEFAULT_TRAIN,
    schedule="paper",
    epochs=100_000,
    eta=4e-06,
    eta_mem=4e-06,
    normalise="off",
    hidden_error="normalised",
)


@dataclass(frozen=True)
class WeightsSpec:
    """One weights file to train: its name, training source, settings and split."""

    name: str
    source: str  # a dataset name, or "ngsim"
    settings: TrainSettings
    test_fraction: float
    packaged: str | None = None  # the predictor/weights/<name>.npz it reproduces
    description: str = ""
    split: str = "vehicle"


WEIGHTS: tuple[WeightsSpec, ...] = (
    WeightsSpec(
        "synthetic",
        "large",
        HORIZON_SYNTHETIC_TRAIN,
        0.0,
        "synthetic",
        "shipped default: horizon network with context on the large synthetic set",
    ),
    WeightsSpec(
        "synthetic-paper",
        "large",
        DEFAULT_TRAIN,
        0.0,
        "synthetic-paper",
        "the paper network, project schedule, on the large synthetic set",
    ),
    WeightsSpec("paper-default", "paper", DEFAULT_TRAIN, 0.0, None, "project schedule on the paper preset"),
    WeightsSpec(
        "paper-protocol", "paper", PAPER_TRAIN, 0.0, None, "the paper's protocol on the paper preset"
    ),
    WeightsSpec(
        "ngsim",
        "ngsim",
        HORIZON_TRAIN,
        0.2,
        "ngsim",
        "shipped NGSIM weights: horizon network with context, vehicle-level split",
    ),
    WeightsSpec(
        "ngsim-window",
        "ngsim",
        HORIZON_TRAIN,
        0.25,
        None,
        "horizon network with context, split by recording window",
        split="window",
    ),
    WeightsSpec(
        "ngsim-paper",
        "ngsim",
        DEFAULT_TRAIN,
        0.2,
        "ngsim-paper",
        "the paper network, project schedule, vehicle-level split",
    ),
)

# The sequence MNN (`train --model mnn`), as the packaged synthetic-seq and ngsim-seq were trained:
# hidden 64 or 128 and 6 modes, chosen by the validation loss; Adam, at most 40 epochs and 900 s a fit.
SEQ_TRAIN = SeqSettings(
    hidden=(64, 128), modes=(6,), fit=FitSettings(max_epochs=40, max_seconds=900.0, seed=0)
)
# --quick: one small network, two epochs (the chain runs end to end, the numbers mean nothing).
QUICK_SEQ_TRAIN = SeqSettings(
    hidden=(8,), modes=(2,), fit=FitSettings(max_epochs=2, max_seconds=60.0, seed=0)
)


@dataclass(frozen=True)
class SeqWeightsSpec:
    """One sequence-MNN weights file to train (`train --model mnn`): name, source, settings, split."""

    name: str
    source: str  # a dataset name, or "ngsim"
    settings: SeqSettings
    test_fraction: float
    packaged: str | None = None
    description: str = ""
    split: str = "vehicle"


SEQ_WEIGHTS: tuple[SeqWeightsSpec, ...] = (
    SeqWeightsSpec(
        "synthetic-seq",
        "large",
        SEQ_TRAIN,
        0.0,
        "synthetic-seq",
        "the sequence MNN (neighbours, K modes with a spread) on the large synthetic set",
    ),
    SeqWeightsSpec(
        "ngsim-seq",
        "ngsim",
        SEQ_TRAIN,
        0.25,
        "ngsim-seq",
        "the sequence MNN on NGSIM, split by recording window",
        split="window",
    ),
)

# Online check: seconds of traffic and env seed (no dataset has it as an episode seed).
ONLINE_SECONDS, QUICK_ONLINE_SECONDS = 60.0, 10.0
ONLINE_SEED = 20261212
