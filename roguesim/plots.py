"""Figures (matplotlib, Agg): an evaluation's RMSE against horizon and sample windows, and a realism
report's speeds over time and headways."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from roguesim.errors import RoguesimError

if TYPE_CHECKING:
    from roguesim.realism import Trajectories

# A stable colour per predictor so figures compare across runs.
# The MNN green and the truth red, as in the videos.
_COLOURS = {
    "mnn": "tab:green",
    "cv": "tab:blue",
    "cv_mean1s": "tab:cyan",
    "ca": "tab:purple",
    "kalman_cv": "tab:orange",
    "kalman_ca": "tab:olive",
    "ridge": "black",
}


def _per_step_rmse(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.sum((pred - truth) ** 2, axis=2), axis=0))


def check_plot_path(path: str | Path) -> Path:
    """The figure's path if it names a .png in an existing directory."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise RoguesimError(f"--plot {path}: expected a .png file name")
    if not path.parent.is_dir():
        raise RoguesimError(f"--plot {path}: directory {path.parent} does not exist")
    return path


def plot_evaluation(evaluation, path: str | Path, samples: int = 6, seed: int = 0) -> Path:
    """Write a PNG: RMSE vs horizon for every predictor, and `samples` windows drawn at random."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = check_plot_path(path)
    windows, dt = evaluation.windows, evaluation.dt
    steps = windows.future.shape[1]
    t = dt * np.arange(1, steps + 1)
    cols = 3
    rows = 1 + int(np.ceil(samples / cols))
    fig = plt.figure(figsize=(12, 3.2 * rows), layout="constrained")
    grid = fig.add_gridspec(rows, cols)
    # Left: RMSE in metres, its axis capped at 1.5x the worst of MNN and CV so that a predictor
    # that diverges (constant acceleration) cannot flatten the others. Right: each as a ratio of
    # constant velocity's, where the MNN-vs-CV difference is read directly.
    ax = fig.add_subplot(grid[0, :2])
    ratio_ax = fig.add_subplot(grid[0, 2])
    curves = {name: _per_step_rmse(pred, windows.future) for name, pred in evaluation.predictions.items()}
    cv = curves.get("cv")
    for name, curve in curves.items():
        style = {"label": name, "color": _COLOURS.get(name), "lw": 2.5 if name == "mnn" else 1.4}
        ax.plot(t, curve, **style)
        if cv is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio_ax.plot(t, curve / cv, **style)
    anchors = [curves[n][-1] for n in ("mnn", "cv") if n in curves and np.isfinite(curves[n][-1])]
    if anchors:
        ax.set_ylim(0, 1.5 * max(anchors))
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel("RMSE (m)")
    ax.set_title(f"RMSE vs horizon: {len(windows)} windows, {len(windows.vehicles)} vehicles")
    ax.grid(alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    ratio_ax.axhline(1.0, color="0.3", lw=0.8)
    ratio_ax.set_ylim(0.4, 1.3)
    ratio_ax.set_xlabel("horizon (s)")
    ratio_ax.set_ylabel("RMSE / constant velocity's")
    ratio_ax.set_title("relative to constant velocity", fontsize=9)
    ratio_ax.grid(alpha=0.3)
    rng = np.random.default_rng(seed)
    picks = rng.choice(len(windows), size=min(samples, len(windows)), replace=False)
    for k, i in enumerate(picks):
        sub = fig.add_subplot(grid[1 + k // cols, k % cols])
        origin = windows.history[i, -1]
        hist = windows.history[i] - origin
        truth = windows.future[i] - origin
        sub.plot(hist[:, 0], hist[:, 1], "k.-", ms=3, lw=1, label="history")
        sub.plot(truth[:, 0], truth[:, 1], "r.:", ms=3, lw=1, label="truth")
        for name in ("mnn", "cv"):
            if name in evaluation.predictions:
                pred = evaluation.predictions[name][i] - origin
                sub.plot(pred[:, 0], pred[:, 1], "-", color=_COLOURS[name], lw=1.5, label=name)
        sub.set_title(windows.tracks[windows.track_index[i]].key, fontsize=7)
        sub.set_xlabel("x along road (m)", fontsize=7)
        sub.set_ylabel("y across (m)", fontsize=7)
        sub.tick_params(labelsize=7)
        sub.grid(alpha=0.3)
        if k == 0:
            sub.legend(fontsize=6)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_report(rep: dict, traj: Trajectories, path: str | Path) -> None:
    """Speeds over time and the headway histogram of normal cars above 15 m/s, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roguesim.realism import CAR_CLASSES, leaders

    out = check_plot_path(path)
    lead = leaders(traj)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
    t = [w["start"] for w in rep["speed_over_time"]]
    a.plot(t, [w["mean_speed"] for w in rep["speed_over_time"]], marker="o", label="mean speed [m/s]")
    a.plot(t, [100 * w["share_below_1ms"] for w in rep["speed_over_time"]], marker="s", label="% below 1 m/s")
    a.set_xlabel("time [s]")
    a.legend()
    a.set_title("speeds over time")
    sel = (
        np.isin(traj.behaviour, ["normal", "ngsim"])
        & np.isin(traj.vehicle_class, list(CAR_CLASSES))
        & (traj.speed >= 15)
        & np.isfinite(lead.headway)
    )
    b.hist(np.clip(lead.headway[sel], 0, 6), bins=60, range=(0, 6), density=True)
    b.set_xlabel("time headway, normal cars above 15 m/s [s]")
    b.set_title("headways")
    fig.savefig(out, dpi=110)
    plt.close(fig)
