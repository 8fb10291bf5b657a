"""The results tables of `roguesim reproduce` (Markdown): per-predictor RMSE beside the paper's,
live RMSE, the targets, and the whole results document."""

from __future__ import annotations

from collections.abc import Sequence

from roguesim.reproduce_settings import WEIGHTS

# The paper's NGSIM US-101 table (RMSE in metres at 1..5 s), for the README's side-by-side view.
PAPER_TABLE = {
    "CV (paper)": [0.73, 1.78, 3.13, 4.78, 6.68],
    "CS-LSTM (paper)": [0.61, 1.27, 2.09, 3.10, 4.37],
    "UST-180 (paper)": [0.56, 1.15, 1.82, 2.58, 3.45],
    "MNN (paper)": [0.36, 0.85, 1.38, 1.92, 2.74],
}


_NAMES = {
    "mnn": "MNN",
    "cv": "constant velocity (last step)",
    "cv_mean1s": "constant velocity (1 s mean)",
    "ca": "constant acceleration",
    "kalman_cv": "Kalman, CV model",
    "kalman_ca": "Kalman, CA model",
    "ridge": "interaction-aware ridge",
}


def _cells(values: Sequence[float]) -> str:
    return " | ".join(f"{v:.2f}" for v in values)


def results_table(evaluation: dict, paper: dict[str, list[float]] | None = None) -> str:
    """A Markdown table: field RMSE 1..5 s, the paper's formula, ADE, FDE for each predictor."""
    heads = [f"{h:g} s" for h in evaluation["horizons_s"]]
    lines = [
        f"{evaluation['windows']} windows from {evaluation['vehicles']} vehicles "
        f"(dt {evaluation['dt']:g} s; {evaluation['subset']})",
        "",
        "| predictor | "
        + " | ".join(f"RMSE {h}" for h in heads)
        + " | "
        + " | ".join(f"paper {h}" for h in heads)
        + " | ADE | FDE | windows |",
        "|---" * (2 * len(heads) + 4) + "|",
    ]
    for name, s in evaluation["predictors"].items():
        label = f"**{_NAMES.get(name, name)}**" if name == "mnn" else _NAMES.get(name, name)
        lines.append(
            f"| {label} | {_cells(s['rmse'])} | {_cells(s['rmse_paper'])} | "
            f"{s['ade']:.2f} | {s['fde']:.2f} | {evaluation['windows']} |"
        )
    for name, values in (paper or {}).items():
        blank = " | ".join("" for _ in heads)
        lines.append(f"| {name} | {_cells(values)} | {blank} | | | |")
    return "\n".join(lines)


def online_table(online: dict[str, dict]) -> str:
    """Live RMSE of each weights file in the env beside constant velocity's."""
    first = next(iter(online.values()))
    heads = [f"{h:g} s" for h in first["horizons"]]
    lines = [
        "| weights | predictor | " + " | ".join(heads) + " | scored at 5 s |",
        "|---|---|" + "---|" * len(heads) + "---|",
    ]

    def fmt(v: float | None) -> str:
        return "--" if v is None else f"{v:.2f}"

    for name, acc in online.items():
        for who, key in (("MNN", "mnn"), ("constant velocity", "cv")):
            lines.append(
                f"| {name} | {who} | " + " | ".join(fmt(v) for v in acc[key]) + f" | {acc['count'][-1]} |"
            )
    return "\n".join(lines)


def targets(evaluation: dict, ngsim: bool = False) -> dict:
    """The targets: synthetic, MNN 5 s RMSE <= 0.55 x CV's and below every baseline (the ridge
    included) at 1..5 s; NGSIM, <= 0.80 x CV's and below CV at 1..5 s."""
    preds = evaluation["predictors"]
    mnn = preds["mnn"]["rmse"]
    ratio = mnn[-1] / preds["cv"]["rmse"][-1]
    others = ["cv"] if ngsim else [n for n in preds if n != "mnn"]
    below = [all(mnn[i] < preds[n]["rmse"][i] for n in others) for i in range(len(mnn))]
    limit = 0.80 if ngsim else 0.55
    return {
        "ratio_5s_to_cv": ratio,
        "ratio_target": limit,
        "ratio_met": ratio <= limit,
        "below_what": "constant velocity" if ngsim else "every baseline",
        "below_every_baseline": below,
        "below_met": all(below),
    }


def render_markdown(results: dict) -> str:
    """The results document: commands with times, tables, online check, reproduction check."""
    kind = "quick" if results["quick"] else "full"
    out = [
        f"# roguesim reproduce ({kind}) in {results['out']}",
        "",
        f"Total time: {results['total_seconds']:.0f} s.",
        "",
        "## Commands",
        "",
    ]
    for step in results["steps"]:
        out.append(f"- {step['title']} ({step['seconds']:.1f} s): `{step['command']}`")
    out += [
        "",
        "Episode seeds per dataset (held-out disjoint from training): "
        + "; ".join(f"{k}: {len(v)} episodes" for k, v in results["seeds"].items()),
        "",
    ]
    sources = {w.name: w for w in WEIGHTS}
    for name, evaluation in results["evaluations"].items():
        spec = sources.get(name)
        ngsim = spec is not None and spec.source == "ngsim"
        where = "synthetic held-out episodes"
        if spec is not None and ngsim:
            where = (
                "NGSIM held-out recording windows" if spec.split == "window" else "NGSIM held-out vehicles"
            )
        out += [
            f"## Weights {name!r} on {where}",
            "",
            results_table(evaluation, PAPER_TABLE if ngsim else None),
            "",
        ]
        t = targets(evaluation, ngsim)
        out += [
            f"MNN 5 s RMSE / CV's: {t['ratio_5s_to_cv']:.3f} (target <= {t['ratio_target']}: "
            f"{'met' if t['ratio_met'] else 'missed'}); below {t['below_what']} at 1..5 s: "
            f"{t['below_every_baseline']}",
            "",
        ]
    if results["online"]:
        out += ["## Online (live RMSE in rogue-highway-v0)", "", online_table(results["online"]), ""]
    if results["comparison"]:
        out += ["## Reproduced weights vs packaged", ""]
        for name, c in results["comparison"].items():
            out.append(
                f"- {name}: "
                + (
                    c["error"]
                    if "error" in c
                    else f"max |difference| {c['max_abs_diff']:.3g} "
                    f"({'identical' if c['identical'] else 'differs'})"
                )
            )
    return "\n".join(out) + "\n"
