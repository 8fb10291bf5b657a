"""Regenerate the datasets, the packaged weights and the results tables from scratch.

Every step calls the library function behind a documented `roguesim` command (`generate`,
`train`, `evaluate`) with the same settings, and is shown as that command, so the commands the
README gives for each shipped weights file do exactly what ran.
Then the online check (60 s of `rogue-highway-v0` with each weights file predicting live), the
tables (Markdown and JSON) and a comparison of the reproduced weights with the packaged ones.

Data layout under the output directory:
    data/paper, data/large, data/heldout    generated datasets (training sets and the held-out set)
    weights/*.npz                           trained weights
    eval/*.json                             `roguesim evaluate --json` outputs
    rmse_synthetic.png, rmse_ngsim.png      `roguesim evaluate --plot` figures
    results.json, results.md                every figure, command and time

The held-out synthetic episodes come from a base seed no training set uses, and the episode seeds
recorded in the metadata are checked to be disjoint before anything is trained.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from roguesim.errors import RoguesimError
from roguesim.reproduce_plan import Plan, Step, evaluate_step, generate_step, train_step
from roguesim.reproduce_settings import (
    DATASETS,
    HELDOUT_SET,
    ONLINE_SECONDS,
    ONLINE_SEED,
    QUICK_DATASETS,
    QUICK_ONLINE_SECONDS,
    SEQ_WEIGHTS,
    TRAINING_SETS,
    WEIGHTS,
    SeqWeightsSpec,
    WeightsSpec,
)
from roguesim.reproduce_tables import PAPER_TABLE, online_table, render_markdown, results_table, targets

__all__ = [
    "DATASETS",
    "PAPER_TABLE",
    "QUICK_DATASETS",
    "SEQ_WEIGHTS",
    "WEIGHTS",
    "Plan",
    "SeqWeightsSpec",
    "Step",
    "WeightsSpec",
    "check_disjoint_seeds",
    "compare_seq_weights",
    "compare_weights",
    "evaluate_step",
    "generate_step",
    "online_check",
    "online_table",
    "render_markdown",
    "reproduce",
    "results_table",
    "targets",
    "train_step",
]


def episode_seeds(directory: Path) -> set[int]:
    """Episode seeds recorded in a dataset's metadata."""
    from roguesim.dataset import list_episodes

    return {int(info.seed) for info in list_episodes(directory) if info.seed is not None}


def check_disjoint_seeds(plan: Plan) -> dict[str, list[int]]:
    """Episode seeds per dataset; RoguesimError if a held-out seed is also a training seed."""
    made = set(plan.datasets())
    sets = [name for name in (*TRAINING_SETS, HELDOUT_SET) if name in made]
    seeds = {name: sorted(episode_seeds(plan.dataset_dir(name))) for name in sets}
    held = set(seeds.get(HELDOUT_SET, []))
    for name in (n for n in TRAINING_SETS if n in seeds):
        common = held & set(seeds[name])
        if common:
            raise RoguesimError(
                f"{plan.dataset_dir(HELDOUT_SET)}: episode seed {min(common)} is "
                f"also in training set {plan.dataset_dir(name)}"
            )
    if ONLINE_SEED in held.union(*map(set, seeds.values())):
        raise RoguesimError(f"online check seed {ONLINE_SEED} is a dataset episode seed")
    return seeds


def run_step(step: Step) -> float:
    """Run one step (a library call); seconds taken. Library errors propagate as they are."""
    started = time.perf_counter()
    step.run()
    return time.perf_counter() - started


def online_check(weights: str | Path, seconds: float, seed: int = ONLINE_SEED) -> dict:
    """Live RMSE of the env's online predictor with these weights over `seconds` of traffic."""
    from roguesim import envs

    env = envs.RogueHighwayEnv(
        config={
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "duration": seconds,
            "prediction": {"weights": str(weights)},
        }
    )
    try:
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(None)
            done = terminated or truncated
        predictor = env.online_predictor
        if predictor is None:  # the config asks for prediction, so the env always makes one
            raise RoguesimError(f"online check with weights {weights}: the env made no online predictor")
        accuracy = predictor.accuracy()
    finally:
        env.close()
    return {"seconds": seconds, "seed": seed, **accuracy}


def compare_weights(reproduced: Path, packaged: str) -> dict:
    """Largest absolute difference of every parameter between two weights files."""
    from roguesim.predictor import PredictorError, load_weights
    from roguesim.predictor.mnn import PARAM_NAMES
    from roguesim.predictor.weights_io import resolve_weights

    try:
        path = resolve_weights(packaged)
    except PredictorError as exc:  # a missing packaged file is a finding to report, not a failure
        return {"packaged": packaged, "error": str(exc)}
    a, b = load_weights(reproduced), load_weights(path)
    if a.hidden_size != b.hidden_size:
        return {"packaged": str(path), "max_abs_diff": math.inf, "identical": False}
    if a.sizes != b.sizes or a.inputs != b.inputs or a.horizon != b.horizon:
        return {"packaged": str(path), "max_abs_diff": math.inf, "identical": False}
    names = (*PARAM_NAMES, "norm_scale", "out_scale")
    diff = max(float(np.max(np.abs(getattr(a, n) - getattr(b, n)))) for n in names)
    diff = max(diff, abs(a.a - b.a), abs(a.dt - b.dt))
    return {"packaged": str(path), "max_abs_diff": diff, "identical": diff == 0.0}


def compare_seq_weights(reproduced: Path, packaged: str) -> dict:
    """Largest absolute difference of every parameter between two sequence-MNN weights files."""
    from roguesim.predictor import PredictorError
    from roguesim.predictor.weights_io import load_model, resolve_weights

    try:
        path = resolve_weights(packaged)
    except PredictorError as exc:  # a missing packaged file is a finding to report, not a failure
        return {"packaged": packaged, "error": str(exc)}
    a, b = load_model(reproduced), load_model(path)
    pa, pb = a.params, b.params
    if {k: np.shape(v) for k, v in pa.items()} != {k: np.shape(v) for k, v in pb.items()}:
        return {"packaged": str(path), "max_abs_diff": math.inf, "identical": False}
    diff = max(float(np.max(np.abs(np.asarray(pa[k]) - np.asarray(pb[k])))) for k in pa)
    return {"packaged": str(path), "max_abs_diff": diff, "identical": diff == 0.0}


# ---------------------------------------------------------------------------------------- driver


class _Progress:
    """`[k/N] title (elapsed S s)` lines through `echo`."""

    def __init__(self, echo: Callable[[str], None], total: int) -> None:
        self.echo = echo
        self.total = total
        self.started = time.perf_counter()

    def line(self, k: int, title: str) -> None:
        """Announce step `k`."""
        self.echo(f"[{k}/{self.total}] {title} (elapsed {time.perf_counter() - self.started:.0f} s)")


def _run_steps(plan: Plan, log: _Progress) -> tuple[list[dict], dict[str, list[int]]]:
    """Every step of the plan in order (the seed check after the last dataset); (step records, seeds)."""
    done: list[dict] = []
    seeds: dict[str, list[int]] = {}
    last_generate = max((i for i, s in enumerate(plan.steps, 1) if s.argv[0] == "generate"), default=0)
    for k, step in enumerate(plan.steps, 1):
        log.line(k, step.title)
        log.echo(f"    $ {step.command}")
        seconds = run_step(step)
        log.echo(f"    done in {seconds:.1f} s")
        done.append({"title": step.title, "command": step.command, "seconds": round(seconds, 2)})
        if k == last_generate:  # before any training: the held-out seeds must be new
            seeds = check_disjoint_seeds(plan)
            held = len(seeds.get(HELDOUT_SET, []))
            log.echo(f"    episode seeds: held-out {held} episodes, none in a training set")
    return done, seeds


def _run_online(
    plan: Plan, specs: list[Any], seconds_online: float, log: _Progress, done: list[dict]
) -> dict[str, dict]:
    """The online check of every weights file (numbered after the plan's steps); records go to `done`."""
    online_results: dict[str, dict] = {}
    for k, spec in enumerate(specs, len(plan.steps) + 1):
        log.line(k, f"online check: {seconds_online:g} s of rogue-highway-v0 with weights {spec.name!r}")
        t0 = time.perf_counter()
        online_results[spec.name] = online_check(plan.weights_path(spec.name), seconds_online)
        done.append(
            {
                "title": f"online check with weights {spec.name!r}",
                "command": f"roguesim.reproduce.online_check("
                f"{str(plan.weights_path(spec.name))!r}, {seconds_online:g})",
                "seconds": round(time.perf_counter() - t0, 2),
            }
        )
    return online_results


def reproduce(
    out: str | Path,
    *,
    quick: bool = False,
    workers: int = 1,
    ngsim: str | Path | None = None,
    online: bool = True,
    progress: bool = False,
    echo: Callable[[str], None] | None = None,
    only: tuple[str, ...] | None = None,
) -> dict:
    """Run the whole chain into `out`; returns (and writes) the results. Prints progress lines."""
    echo = echo or (lambda line: print(line, file=sys.stderr, flush=True))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise RoguesimError(f"workers = {workers!r}: must be an integer >= 1")
    if ngsim is not None and not Path(ngsim).is_file():
        raise RoguesimError(
            f"NGSIM file {ngsim} does not exist (pass an NGSIM trajectory CSV, or leave "
            f"--ngsim out to skip the NGSIM weights)"
        )
    if ngsim is None:
        echo("NGSIM: no --ngsim FILE given, so the NGSIM weights and table are skipped")
    plan = Plan(
        Path(out),
        quick=quick,
        workers=workers,
        ngsim=None if ngsim is None else Path(ngsim),
        progress=progress,
        only=only,
    )
    for sub in ("weights", "eval"):
        (plan.out / sub).mkdir(parents=True, exist_ok=True)
    seq_specs = plan.seq_weights()
    specs: list[Any] = [*plan.weights(), *seq_specs]
    # The sequence MNN runs live only at the env's observation step: NGSIM's 10 Hz ones are not checked.
    live = [w for w in specs if not (w in seq_specs and w.source == "ngsim")]
    log = _Progress(echo, len(plan.steps) + (len(live) if online else 0) + 1)
    done, seeds = _run_steps(plan, log)
    evaluations = {
        spec.name: json.loads(plan.eval_path(spec.name).read_text(encoding="utf-8")) for spec in specs
    }
    seconds_online = QUICK_ONLINE_SECONDS if quick else ONLINE_SECONDS
    online_results = _run_online(plan, live, seconds_online, log, done) if online else {}
    log.line(len(plan.steps) + (len(live) if online else 0) + 1, "tables and reproduction check")
    comparison = (
        {}
        if quick
        else {
            spec.name: (compare_seq_weights if spec in seq_specs else compare_weights)(
                plan.weights_path(spec.name), spec.packaged
            )
            for spec in specs
            if spec.packaged
        }
    )
    sources = {w.name: w.source for w in WEIGHTS} | {w.name: w.source for w in SEQ_WEIGHTS}
    results: dict[str, Any] = {
        "out": str(plan.out),
        "quick": quick,
        "steps": done,
        "seeds": seeds,
        "evaluations": evaluations,
        "online": online_results,
        "comparison": comparison,
        "targets": {name: targets(ev, sources.get(name) == "ngsim") for name, ev in evaluations.items()},
        "total_seconds": round(time.perf_counter() - log.started, 1),
    }
    (plan.out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    (plan.out / "results.md").write_text(render_markdown(results), encoding="utf-8")
    echo(f"wrote {plan.out / 'results.md'} and results.json; total time {results['total_seconds']:.0f} s")
    return results
