"""Regenerate docs/results.md: every table of the sequence MNN beside the project's other models.

    python benchmarks/results_tables.py --heldout DIR/heldout --ngsim us101-dev.csv [--out docs/results.md] \
        [--save figures.json] [--reference syn.json ngsim.json]
    python benchmarks/results_tables.py --heldout - --ngsim - --render figures.json   # page only

Scores (library calls, the same as `roguesim evaluate`): on the synthetic held-out episodes the
packaged `synthetic-seq` weights (sequence MNN), `synthetic` (horizon network) and
`synthetic-paper` (paper network) with the ridge on the MNN's inputs, the baselines, CV with a
fitted spread, per behaviour; on NGSIM the packaged `ngsim-seq` weights on their held-out
recording windows beside the paper and horizon networks trained on the same split, and the
sequence MNN pooled over 4 folds of whole recording windows (every window held out once). The
page's generated part ends at a marker; everything after it (the earlier issues' results) is kept
as it is. About 10 minutes on the 2-core dev machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from roguesim.predictor.metrics import horizon_steps, nll_at
from roguesim.predictor.protocol import evaluate, select_evaluation_tracks, train_with_split
from roguesim.predictor.seqeval import by_behaviour, evaluate_seq, spread
from roguesim.predictor.seqtrain import SeqSettings, train_seq
from roguesim.predictor.train import TrainSettings
from roguesim.predictor.weights_io import load_model, load_weights
from roguesim.predictor.windows import recording_windows
from roguesim.recording import load_recording

MARKER = "<!-- generated above by benchmarks/results_tables.py; kept as written below -->"
NAMES = {
    "mnn": "**sequence MNN (K modes, mixture mean)**",
    "horizon": "MNN, horizon network (issue 13)",
    "paper": "MNN, paper network (2-6-2, paper's rule)",
    "ridge": "ridge on the same inputs",
    "cv": "constant velocity (last step)",
    "cv_mean1s": "constant velocity (1 s mean)",
    "ca": "constant acceleration",
    "kalman_cv": "Kalman, CV model",
    "kalman_ca": "Kalman, CA model",
}


def fmt(values, digits: int = 2, sep: str = " | ") -> str:
    """The values to `digits` decimals, joined by `sep`."""
    return sep.join(f"{v:.{digits}f}" for v in values)


def rmse_table(scores: dict, order: list[str]) -> list[str]:
    """The RMSE table (per horizon second, ADE, FDE, ratios to CV) of the predictors in `order`."""
    cv5 = scores["cv"]["rmse"][-1]
    lines = [
        "| predictor | 1 s | 2 s | 3 s | 4 s | 5 s | ADE | FDE | 1 s / CV | 5 s / CV |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in order:
        if name not in scores:
            continue
        s = scores[name]
        lines.append(
            f"| {NAMES.get(name, name)} | {fmt(s['rmse'])} | {s['ade']:.2f} | {s['fde']:.2f} | "
            f"{s['rmse'][0] / scores['cv']['rmse'][0]:.3f} | {s['rmse'][-1] / cv5:.3f} |"
        )
    return lines


def dist_table(scores: dict) -> list[str]:
    """The distribution table (modes, minADE/FDE, NLL, coverage) of the MNN, the ridge and CV."""
    lines = [
        "| predictor | K | minADE | minFDE | NLL 1 s | 2 s | 3 s | 4 s | 5 s | 50 % cover (1 / 5 s) "
        "| 90 % cover 1 s | 2 s | 3 s | 4 s | 5 s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ("mnn", "ridge", "cv"):
        s = scores[name]
        c = s["coverage"]
        lines.append(
            f"| {NAMES[name]} | {s['modes']} | {s['min_ade']:.2f} | {s['min_fde']:.2f} | {fmt(s['nll'])} | "
            f"{c['50'][0]:.2f} / {c['50'][-1]:.2f} | {fmt(c['90'])} |"
        )
    return lines


def synthetic(heldout: str, weights: str) -> dict:
    """Every synthetic table's numbers."""
    started = time.perf_counter()
    rec, _ = load_recording(data=heldout)
    model = load_model(weights)
    result = evaluate_seq(model, rec, rec.tracks)
    scores = dict(result.scores)
    preds = dict(result.predictions)
    for key, name in (("horizon", "synthetic"), ("paper", "synthetic-paper")):
        other = evaluate(load_weights(name), rec.tracks, baselines={})
        assert np.array_equal(other.windows.future, result.windows.future)  # the same windows
        scores[key] = other.scores["mnn"]
        preds[key] = other.predictions["mnn"]
    w = result.windows
    behaviour = by_behaviour(
        w.tracks,
        w.track_index,
        {k: preds[k] for k in ("mnn", "horizon", "paper", "ridge", "cv")},
        w.future,
        w.dt,
    )
    return {
        "scores": scores,
        "by_behaviour": behaviour,
        "windows": len(w),
        "vehicles": len(w.vehicles),
        "settings": model.settings,
        "seconds": time.perf_counter() - started,
    }


def ngsim_split(path: str, weights: str) -> dict:
    """The packaged NGSIM weights on their held-out recording windows, the older networks beside."""
    rec, _ = load_recording(ngsim=path, min_duration=0.0)
    model = load_model(weights)
    test, subset = select_evaluation_tracks(model, rec.tracks)  # type: ignore[arg-type]
    result = evaluate_seq(model, rec, test, subset=subset)
    scores = dict(result.scores)
    split = model.provenance["split"]
    for key, settings in (("horizon", TrainSettings.for_model("horizon")), ("paper", TrainSettings())):
        params = train_with_split(
            rec.tracks,
            settings,
            test_fraction=split["test_fraction"],
            seed=split["seed"],
            progress=False,
            split="window",
        )
        other = evaluate(params, test, baselines={})
        assert np.array_equal(other.windows.future, result.windows.future)
        scores[key] = other.scores["mnn"]
    return {"scores": scores, "windows": len(result.windows), "subset": subset, "settings": model.settings}


def ngsim_folds(path: str, weights: str, folds: int = 4) -> dict:
    """The sequence MNN (the packaged weights' chosen size) pooled over folds of recording windows."""
    rec, _ = load_recording(ngsim=path, min_duration=0.0)
    chosen = load_model(weights).settings["chosen"]
    base = SeqSettings()
    settings = dataclasses.replace(base, hidden=(chosen["hidden"],), modes=(chosen["modes"],))
    groups = np.array(recording_windows(rec.tracks))
    parts = np.array_split(np.random.default_rng(0).permutation(groups.max() + 1), folds)
    ks = horizon_steps(0.1)
    sse: dict[str, np.ndarray] = {}
    nll: dict[str, float] = {}
    count = 0
    for held in parts:
        mask = np.isin(groups, held)
        train = [t for t, m in zip(rec.tracks, mask) if not m]
        test = [t for t, m in zip(rec.tracks, mask) if m]
        model = train_seq(rec, train, settings)
        result = evaluate_seq(model, rec, test, allow_overlap=True)
        w = result.windows
        for key in ("mnn", "ridge", "cv", "kalman_cv"):
            err = np.sum((result.predictions[key] - w.future) ** 2, axis=2)[:, ks - 1].sum(axis=0)
            sse[key] = sse.get(key, 0.0) + err
        d = result.distribution
        n = len(w)
        nll["mnn"] = (
            nll.get("mnn", 0.0) + n * nll_at(d["modes"], d["sigma"], d["mode_probs"], w.future, ks)[-1]
        )
        sig = spread(model, "cv_sigma", n, w.future.shape[1])
        nll["cv"] = (
            nll.get("cv", 0.0)
            + n * nll_at(result.predictions["cv"][:, None], sig, np.ones((n, 1)), w.future, ks)[-1]
        )
        count += n
    return {
        "rmse": {k: (np.sqrt(v / count)).tolist() for k, v in sse.items()},
        "nll5": {k: v / count for k, v in nll.items()},
        "windows": count,
        "folds": folds,
    }


def verdict(ok: bool) -> str:
    """The targets table's verdict cell: met, or missed in bold."""
    return "met" if ok else "**missed**"


def main() -> None:
    """The command line (usage in the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heldout", required=True, help="synthetic held-out dataset (roguesim generate)")
    ap.add_argument("--ngsim", required=True, help="NGSIM trajectory file")
    ap.add_argument("--synthetic-weights", default="synthetic-seq")
    ap.add_argument("--ngsim-weights", default="ngsim-seq")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "results.md"))
    ap.add_argument("--save", metavar="FILE.json", help="also write every figure computed")
    ap.add_argument("--render", metavar="FILE.json", help="write the page from a --save file (no scoring)")
    ap.add_argument(
        "--reference",
        nargs=2,
        metavar=("SYNTHETIC.json", "NGSIM.json"),
        help="the MLP reference's figures (benchmarks/seq_reference.py --json) for a table beside the MNN",
    )
    args = ap.parse_args()
    if args.render:
        figures = json.loads(Path(args.render).read_text())
    else:
        started = time.perf_counter()
        syn = synthetic(args.heldout, args.synthetic_weights)
        print(f"synthetic: {syn['windows']} windows ({syn['seconds']:.0f} s)", flush=True)
        ng = ngsim_split(args.ngsim, args.ngsim_weights)
        print(f"NGSIM split: {ng['windows']} windows", flush=True)
        pooled = ngsim_folds(args.ngsim, args.ngsim_weights)
        print(f"NGSIM folds: {pooled['windows']} windows ({time.perf_counter() - started:.0f} s)", flush=True)
        figures = json.loads(json.dumps({"synthetic": syn, "ngsim": ng, "pooled": pooled}, default=float))
        if args.save:
            Path(args.save).write_text(json.dumps(figures))
    refs = [json.loads(Path(p).read_text()) for p in args.reference] if args.reference else None
    write_page(Path(args.out), figures["synthetic"], figures["ngsim"], figures["pooled"], refs)
    print(f"wrote {args.out}")


def reference_table(refs: list[dict]) -> list[str]:
    """RMSE of the MLP reference beside the MNN, the ridge and CV on the same windows (both data sets)."""
    lines = [
        "| data | predictor | 1 s | 2 s | 3 s | 4 s | 5 s | 5 s / CV |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in zip(("synthetic", "NGSIM split"), refs):
        for name in ("sequence MNN", "MLP reference", "ridge (same inputs)", "cv"):
            lines.append(f"| {label} | {name} | {fmt(r[name])} | {r[name][-1] / r['cv'][-1]:.3f} |")
        gap = np.asarray(r["sequence MNN"]) / np.asarray(r["MLP reference"])
        lines.append(f"| {label} | gap MNN / MLP | {fmt(gap, 3)} | |")
    return lines


def _target_rows(syn: dict, ng: dict, pooled: dict) -> list[tuple[str, str, bool]]:
    """The issue 21 targets: (target, measured, met) per row."""
    s, n = syn["scores"], ng["scores"]
    ratio = lambda a, b: np.asarray(a) / np.asarray(b)  # noqa: E731
    mnn_cv = ratio(s["mnn"]["rmse"], s["cv"]["rmse"])
    below_ridge = bool(np.all(np.asarray(s["mnn"]["rmse"]) < np.asarray(s["ridge"]["rmse"])))
    worst = max((b["mnn"][-1] / b["cv"][-1], name) for name, b in syn["by_behaviour"].items())
    pr = {k: np.asarray(v) for k, v in pooled["rmse"].items()}
    ng_cv = ratio(n["mnn"]["rmse"], n["cv"]["rmse"])
    cov90 = s["mnn"]["coverage"]["90"]
    return [
        ("Synthetic held-out seeds: MNN at 5 s <= 0.60 x CV", f"{mnn_cv[-1]:.3f}", mnn_cv[-1] <= 0.60),
        ("Synthetic: MNN at 1 s <= 0.45 x CV", f"{mnn_cv[0]:.3f}", mnn_cv[0] <= 0.45),
        (
            "Synthetic: no behaviour above 0.75 x CV at 5 s",
            f"worst {worst[1]} {worst[0]:.3f}",
            worst[0] <= 0.75,
        ),
        ("Synthetic: below the ridge at every horizon", "yes" if below_ridge else "no", below_ridge),
        (
            "NGSIM held-out windows (seeded split): MNN at 5 s <= 0.78 x CV",
            f"{ng_cv[-1]:.3f}; pooled over {pooled['folds']} folds {pr['mnn'][-1] / pr['cv'][-1]:.3f}",
            ng_cv[-1] <= 0.78 and pr["mnn"][-1] / pr["cv"][-1] <= 0.78,
        ),
        (
            "NGSIM: below CV and the ridge at every horizon",
            f"split: {fmt(ng_cv, 3, ' / ')} x CV; pooled: {fmt(pr['mnn'] / pr['cv'], 3, ' / ')} x CV, "
            f"{fmt(pr['mnn'] / pr['ridge'], 3, ' / ')} x ridge",
            bool(
                np.all(ng_cv < 1)
                and np.all(np.asarray(n["mnn"]["rmse"]) < np.asarray(n["ridge"]["rmse"]))
                and np.all(pr["mnn"] < pr["cv"])
                and np.all(pr["mnn"] < pr["ridge"])
            ),
        ),
        (
            "Synthetic: minADE_K <= 0.5 m",
            f"{s['mnn']['min_ade']:.2f} m (K = {s['mnn']['modes']})",
            s["mnn"]["min_ade"] <= 0.5,
        ),
        ("Synthetic: minFDE_K <= 1.3 m", f"{s['mnn']['min_fde']:.2f} m", s["mnn"]["min_fde"] <= 1.3),
        ("Synthetic: NLL at 5 s <= 2.0 nats", f"{s['mnn']['nll'][-1]:.2f}", s["mnn"]["nll"][-1] <= 2.0),
        (
            "Synthetic: 90 % coverage 0.87-0.93 (1..5 s)",
            fmt(cov90, 3, " / "),
            all(0.87 <= c <= 0.93 for c in cov90),
        ),
        (
            "NGSIM: NLL at 5 s >= 0.5 nats below CV's",
            f"split {n['cv']['nll'][-1] - n['mnn']['nll'][-1]:.2f}; pooled "
            f"{pooled['nll5']['cv'] - pooled['nll5']['mnn']:.2f} nats below",
            n["cv"]["nll"][-1] - n["mnn"]["nll"][-1] >= 0.5
            and pooled["nll5"]["cv"] - pooled["nll5"]["mnn"] >= 0.5,
        ),
    ]


def _intro_lines(rows: list[tuple[str, str, bool]]) -> list[str]:
    """The page's heading, how it was generated, and the targets table."""
    return [
        "# Results: trained weights and held-out evaluation",
        "",
        "Generated by `python benchmarks/results_tables.py --heldout DIR/heldout --ngsim us101-dev.csv",
        "--reference syn.json ngsim.json` (the last two written by `benchmarks/seq_reference.py --json`;",
        "do not edit above the marker by hand). RMSE in metres, field convention (sqrt of the mean over",
        "windows of the squared displacement error), 3 s of history, 5 s horizon, every window (stride 1).",
        'The **sequence MNN** ([mnn.md](mnn.md), "Sequence MNN") reads the feature sequence of',
        "`predictor.features` (own state, 7 neighbour slots, traffic ahead, every 0.2 s over 3 s) through",
        "memory neurons and gives K modes with a Gaussian spread; its `positions` are the mixture mean.",
        "The ridge is fitted on the same inputs and windows (penalty chosen on the validation episodes);",
        "CV and the ridge get a zero-mean Gaussian spread per step fitted on the training windows.",
        "",
        "## Targets (issue 21)",
        "",
        "| target | measured | |",
        "|---|---|---|",
        *[f"| {a} | {b} | {verdict(c)} |" for a, b, c in rows],
        "",
    ]


def _synthetic_lines(syn: dict, order: list[str]) -> list[str]:
    """The synthetic held-out section: RMSE and distribution tables, RMSE at 5 s by behaviour."""
    s = syn["scores"]
    chosen = syn["settings"]["chosen"]
    lines = [
        "## Synthetic held-out seeds",
        "",
        "`roguesim generate --out DIR/large --preset paper --episodes 16 --seed 1` (training) and",
        "`roguesim generate --out DIR/heldout --preset paper --episodes 5 --seed 1000` (scored only), both",
        "on today's default (array) engine; `roguesim train --data DIR/large --out synthetic-seq.npz",
        f"--model mnn --test-fraction 0` (hidden size {chosen['hidden']} and {chosen['modes']} modes chosen",
        f"by the validation loss on {syn['settings']['validation']};",
        f"{syn['settings']['seconds']:.0f} s of training). {syn['windows']} windows from {syn['vehicles']}",
        "rogue vehicles of 5 episodes no training episode used.",
        "The horizon and paper rows are the packaged `synthetic` and `synthetic-paper` weights (trained on",
        "the object engine's traffic, issue 13) on the same windows.",
        "",
        *rmse_table(s, order),
        "",
        "Distribution (NLL in nats of the true 2-D position; coverage = share of windows whose true",
        "position lies in the predicted 50 % / 90 % highest-density region):",
        "",
        *dist_table(s),
        "",
        "RMSE at 5 s by behaviour (ratio to CV in brackets):",
        "",
        "| behaviour | sequence MNN | horizon | paper | ridge | CV |",
        "|---|---|---|---|---|---|",
    ]
    for b, p in syn["by_behaviour"].items():
        cv5 = p["cv"][-1]
        cells = [f"{p[k][-1]:.2f} ({p[k][-1] / cv5:.2f})" for k in ("mnn", "horizon", "paper", "ridge")]
        lines.append(f"| {b} | " + " | ".join(cells) + f" | {cv5:.2f} |")
    return lines


def _ngsim_lines(ng: dict, pooled: dict, order: list[str]) -> list[str]:
    """The NGSIM section: the split's tables and the pooled folds' RMSE."""
    n = ng["scores"]
    pr = {k: np.asarray(v) for k, v in pooled["rmse"].items()}
    nc = ng["settings"]["chosen"]
    lines = [
        "",
        "## NGSIM US-101: recording windows never trained on",
        "",
        "`roguesim train --ngsim us101-dev.csv --out ngsim-seq.npz --model mnn --split window",
        f"--test-fraction 0.25` (the packaged `ngsim-seq`; hidden {nc['hidden']}, {nc['modes']} modes), then",
        f"`roguesim evaluate --ngsim us101-dev.csv --weights ngsim-seq`: {ng['windows']} windows",
        f"({ng['subset']}).",
        "The horizon and paper networks are trained on the same split here (the packaged `ngsim`",
        "weights hold out vehicles, not windows, so they would score their own training windows).",
        "",
        *rmse_table(n, order),
        "",
        *dist_table(n),
        "",
        f"Pooled over {pooled['folds']} folds of whole recording windows (every one of the 8 held out once,",
        f"{pooled['windows']} windows; the sequence MNN retrained per fold at the packaged size):",
        "",
        "| predictor | 1 s | 2 s | 3 s | 4 s | 5 s | 5 s / CV | NLL 5 s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in ("mnn", "ridge", "kalman_cv", "cv"):
        nl = f"{pooled['nll5'][k]:.2f}" if k in pooled["nll5"] else ""
        lines.append(f"| {NAMES[k]} | {fmt(pr[k])} | {pr[k][-1] / pr['cv'][-1]:.3f} | {nl} |")
    return lines


def _reference_lines(refs: list[dict]) -> list[str]:
    """The MLP reference section."""
    return [
        "",
        "## The reference: an MLP on the same inputs",
        "",
        "`python benchmarks/seq_reference.py --weights synthetic-seq --train-data DIR/large --test-data",
        "DIR/heldout` and `... --weights ngsim-seq --ngsim us101-dev.csv`: scikit-learn's",
        f"`MLPRegressor` ({refs[0]['mlp']}, early stopping) on the flattened, standardised feature",
        "sequences of the same training windows, targets the same knots; scored on the same held-out",
        "windows.",
        "",
        *reference_table(refs),
    ]


def _kept_text(out: Path) -> str:
    """What an existing page holds below the marker (all but its title when it has none)."""
    if not out.is_file():
        return ""
    text = out.read_text()
    return (
        text.split(MARKER, 1)[1].lstrip("\n")
        if MARKER in text
        else "## Earlier results (issue 13 and before)\n\n" + text.split("\n", 1)[1].lstrip("\n")
    )


def write_page(out: Path, syn: dict, ng: dict, pooled: dict, refs: list[dict] | None) -> None:
    """Write the results page to `out`: the generated sections above the marker, what was below kept."""
    order = ["mnn", "horizon", "paper", "ridge", "cv", "cv_mean1s", "ca", "kalman_cv", "kalman_ca"]
    lines = (
        _intro_lines(_target_rows(syn, ng, pooled))
        + _synthetic_lines(syn, order)
        + _ngsim_lines(ng, pooled, order)
    )
    if refs:
        lines += _reference_lines(refs)
    lines += ["", MARKER, ""]
    out.write_text("\n".join(lines) + "\n" + _kept_text(out))


if __name__ == "__main__":
    main()
