"""The conflict study: do the look-aheads warn of real conflicts in time, and how often falsely?

Runs episodes of `rogue-highway-v0` with the online MNN (the sequence MNN `synthetic-seq` by
default: its modes give each warning a probability) and, at every step, computes the predicted
conflicts twice from the same traffic, both on the criterion the events are counted on
(`roguesim.predictor.conflict_criterion`): from the MNN look-aheads of the ready rogue vehicles
(each pair's risk, the probability of the modes in conflict) and from constant-velocity paths of
the same rogues (each pair's predicted time to conflict). What
really happened is read off the same steps: near-misses of a rogue with its leader or follower
(bumper gap below 1 m, or time to collision below 1.5 s) and crashes involving a rogue. Both
warning systems are scored by `roguesim.predictor.conflict_scoring` at their defaults (risk >=
the threshold; CV within the horizon) and as curves: the MNN over the risk threshold, CV over the
time to conflict at which it warns.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from roguesim.errors import RoguesimError
from roguesim.predictor.conflict_criterion import DEFAULT_THRESHOLD, DRAC_CRITICAL, drac, gap_and_ttc, pet
from roguesim.predictor.conflict_scoring import (
    at_budgets,
    count_events,
    following_conflicts,
    reliability,
    score_curve,
    score_warnings,
)

# Episodes are scored on one time line, each this far after the previous one, so that no alarm or
# event of one episode can run into the next (vehicle ids restart every episode).
_EPISODE_SPACING_S = 1.0e5
_ID_LIMIT = 2**31
# The curves: risk thresholds of the MNN; for constant velocity, how soon a predicted conflict must
# be to warn (its time to conflict at most T [s]). A constant-velocity pair's predicted TTC falls a
# second per second, so that is a warning at a current TTC below 1.5 s + T: a sweep over the TTC
# at which it warns (T = 5, the whole horizon, is its default).
RISK_THRESHOLDS = tuple(round(0.05 * k, 2) for k in range(21))
CV_TIMES = tuple(round(0.25 * k, 2) for k in range(21))
BUDGETS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)  # false alarms per minute


@dataclass(frozen=True)
class StudySettings:
    """What `run_conflict_study` simulates and how it scores."""

    episodes: int = 20
    seed: int = 0
    duration: float = 60.0  # simulated seconds per episode
    weights: str | None = "synthetic-seq"  # the mode predictor; None: the packaged default
    margin: float = 1.0  # warning: predicted bumper gap below this [m]
    gap_min: float = 1.0  # real near-miss: bumper gap below this [m]
    ttc_max: float = 1.5  # real near-miss: time to collision below this [s]
    threshold: float = DEFAULT_THRESHOLD  # risk at which the MNN warns (today's fields)
    min_events: int = 60  # more episodes (up to 4x `episodes`) until this many events
    bootstrap: int = 1000  # resamples of the events for recall's interval

    def check(self) -> None:
        """Refuse settings that make no sense, naming the field."""
        if (
            isinstance(self.episodes, bool)
            or not isinstance(self.episodes, int)
            or not 1 <= self.episodes <= 10_000
        ):
            raise RoguesimError(
                f"StudySettings.episodes = {self.episodes!r}: expected an integer in [1, 10000]"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**31:
            raise RoguesimError(f"StudySettings.seed = {self.seed!r}: expected an integer in [0, 2**31)")
        for name in ("min_events", "bootstrap"):
            count = getattr(self, name)
            if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= 100_000:
                raise RoguesimError(f"StudySettings.{name} = {count!r}: expected an integer in [0, 100000]")
        for name, low, high in (
            ("duration", 1.0, 3600.0),
            ("margin", 0.0, 10.0),
            ("gap_min", 0.0, 10.0),
            ("ttc_max", 0.0, 10.0),
            ("threshold", 0.0, 1.0),
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not np.isfinite(value)
                or not low <= value <= high
            ):
                raise RoguesimError(
                    f"StudySettings.{name} = {value!r}: expected a number in [{low:g}, {high:g}]"
                )


class _Rows:
    """Growing columns (time, a, b, value) of real conflicts or of predicted ones (risk, time)."""

    def __init__(self) -> None:
        self.t: list[np.ndarray] = []
        self.a: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.measures: list[np.ndarray] = []  # real conflicts' (TTC, DRAC, PET) rows

    def add(self, t: float, a: np.ndarray, b: np.ndarray, value: np.ndarray | None = None) -> None:
        if len(a):
            self.t.append(np.full(len(a), t))
            self.a.append(np.asarray(a, dtype=np.int64))
            self.b.append(np.asarray(b, dtype=np.int64))
            self.v.append(np.zeros(len(a)) if value is None else np.asarray(value, dtype=np.float64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self.t:
            return np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        return tuple(np.concatenate(c) for c in (self.t, self.a, self.b, self.v))  # type: ignore[return-value]


def _real_conflicts(
    snap, collisions: list[dict], settings: StudySettings, measures: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """(ids, ids) of the pairs involving a rogue in real conflict at this step; their following
    pairs' surrogate measures (TTC, DRAC, PET) are appended to `measures` as (c, 3) rows."""
    row_of = {int(v): k for k, v in enumerate(snap.vehicle_id.tolist())}
    leader = np.array([row_of.get(int(v), -1) for v in snap.leader_id.tolist()], dtype=np.int64)
    f, lead, ttc = following_conflicts(
        snap.x, snap.speed, snap.length, leader, settings.gap_min, settings.ttc_max
    )
    rogue = snap.is_rogue[f] | snap.is_rogue[lead]
    f, lead, ttc = f[rogue], lead[rogue], ttc[rogue]
    gap, _ = gap_and_ttc(
        snap.x[f], snap.length[f], snap.speed[f], snap.x[lead], snap.length[lead], snap.speed[lead]
    )
    measures.append(
        np.column_stack([ttc, drac(gap, snap.speed[f] - snap.speed[lead]), pet(gap, snap.speed[f])])
    )
    a, b = list(snap.vehicle_id[f]), list(snap.vehicle_id[lead])
    for record in collisions:
        other = int(record["other_id"])
        other_rogue = other in row_of and bool(snap.is_rogue[row_of[other]])
        if other >= 0 and (record["is_rogue"] or other_rogue):
            a.append(int(record["vehicle_id"]))
            b.append(other)
    return np.array(a, dtype=np.int64), np.array(b, dtype=np.int64)


def run_conflict_study(settings: StudySettings, progress: Callable[[int, int], None] | None = None) -> dict:
    """Simulate, warn and score; the `roguesim conflicts --json` object.

    `{"predictors": {"mnn": {...}, "cv": {...}}, "calibration", "episodes", "events", "minutes",
    "seed", "settings"}`; each predictor's entry is `score_warnings`' (events, recall at 1 s and 2 s
    with a bootstrap interval, false alarms per minute, median lead) at its default (the MNN at risk
    >= `threshold`, CV at any predicted conflict within the horizon), on the steps where the
    rogue's MNN look-ahead was ready, plus its `"curve"` (the sweep), `"sweep"` (what its threshold
    is) and `"at_budgets"` (best recall at 2 s within each false-alarm budget). `progress(done,
    planned)` after each episode.
    """
    settings.check()
    real, warn = _Rows(), {"mnn": _Rows(), "cv": _Rows()}
    minutes, episode = 0.0, 0
    limit = 4 * settings.episodes
    while episode < settings.episodes or (
        episode < limit and count_events(*real.arrays()[:3]) < settings.min_events
    ):
        minutes += _run_episode(settings, episode, real, warn)
        episode += 1
        if progress is not None:
            progress(episode, max(settings.episodes, episode))
    real_t, real_a, real_b, _ = real.arrays()
    predictors: dict = {}
    for name, rows in warn.items():
        warn_t, warn_a, warn_b, value = rows.arrays()
        if name == "mnn":
            at_default = value >= settings.threshold - 1e-9

            def raised(t: float, value: np.ndarray = value) -> np.ndarray:
                return value >= t - 1e-9

            levels, sweep = RISK_THRESHOLDS, "risk"
        else:
            at_default = np.isfinite(value)

            def raised(t: float, value: np.ndarray = value) -> np.ndarray:
                return value <= t + 1e-9

            levels, sweep = CV_TIMES, "time_to_conflict"
        keep = at_default & (value > 0 if name == "mnn" else True)
        scored = score_warnings(
            real_t, real_a, real_b, warn_t[keep], warn_a[keep], warn_b[keep], minutes=minutes,
            bootstrap=settings.bootstrap,
        )  # fmt: skip
        curve = score_curve(real_t, real_a, real_b, warn_t, warn_a, warn_b, raised, np.array(levels), minutes)
        # A risk threshold of 0 means any mode in conflict (never a pair without one).
        predictors[name] = _rounded(
            {**scored, "sweep": sweep, "curve": curve, "at_budgets": at_budgets(curve, BUDGETS)}
        )
    m_t, m_a, m_b, m_risk = warn["mnn"].arrays()
    return {
        "predictors": predictors,
        "calibration": _rounded(reliability(real_t, real_a, real_b, m_t, m_a, m_b, m_risk)),
        "episodes": episode,
        "events": count_events(real_t, real_a, real_b),
        "surrogate": _rounded(_surrogate(real.measures)),
        "minutes": round(minutes, 6),
        "seed": settings.seed,
        "settings": {
            "duration": settings.duration,
            "weights": settings.weights or "packaged default",
            "margin": settings.margin,
            "gap_min": settings.gap_min,
            "ttc_max": settings.ttc_max,
            "threshold": settings.threshold,
            "min_events": settings.min_events,
            "bootstrap": settings.bootstrap,
        },
    }


def _surrogate(measures: list[np.ndarray]) -> dict:
    """TTC, DRAC and PET over the samples of the real following conflicts (crashes not included)."""
    m = np.concatenate(measures) if measures else np.zeros((0, 3))
    if not len(m):
        return {"samples": 0}
    ttc, rate, encroach = m.T
    return {
        "samples": int(len(m)),
        "ttc_median": float(np.median(ttc)),
        "drac_median": float(np.median(rate)),
        "drac_above_critical": float(np.mean(rate > DRAC_CRITICAL)),
        "pet_median": float(np.median(encroach)),
        "pet_below_1s": float(np.mean(encroach < 1.0)),
    }


def _run_episode(settings: StudySettings, episode: int, real: _Rows, warn: dict[str, _Rows]) -> float:
    """Simulate one episode, adding its real conflicts and both systems' predicted ones; its minutes."""
    from roguesim.envs import RogueHighwayEnv, traffic_snapshot
    from roguesim.envs.conflict_warnings import bodies_of, constant_velocity_lookahead, step_risks

    env = RogueHighwayEnv(
        config={
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "duration": settings.duration,
            "prediction": {"weights": settings.weights},
            # The env's own warnings are the MNN's rows at the threshold: computed here instead.
            "conflict_margin": None,
        }
    )
    try:
        env.reset(seed=settings.seed + episode)
        offset = episode * _EPISODE_SPACING_S
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(None)
            done = terminated or truncated
            snap = traffic_snapshot(env)
            if len(snap) and int(snap.vehicle_id.max()) >= _ID_LIMIT:
                raise RoguesimError(f"vehicle id {int(snap.vehicle_id.max())} too large to score")
            t = offset + float(info["time"])
            real.add(t, *_real_conflicts(snap, info["collisions"], settings, real.measures))
            op = env.online_predictor
            if op is None:
                raise RoguesimError("the conflict study needs online prediction (config['prediction'])")
            p = op.current
            if not p.ready.any():
                continue
            bodies = bodies_of(snap)
            mnn = step_risks(
                bodies, p.ids, p.ready, p.positions, p.offsets, p.modes, p.mode_probs, gap_min=settings.margin
            )
            warn["mnn"].add(t, mnn["rogue_ids"], mnn["other_ids"], mnn["risk"])
            straight = constant_velocity_lookahead(snap, p.ids, p.offsets)
            cv = step_risks(bodies, p.ids, p.ready, straight, p.offsets, gap_min=settings.margin)
            warn["cv"].add(t, cv["rogue_ids"], cv["other_ids"], cv["time_to_conflict"])
        return float(env.unwrapped.time) / 60.0
    finally:
        env.close()


def _rounded(value: Any) -> Any:
    """Floats rounded to 6 places throughout (times are sums of 0.05 s steps: float dust)."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def format_study(result: dict) -> str:
    """The study as tables: each predictor at its default, both curves, recall within false-alarm
    budgets, and the MNN's calibration."""
    lines = [
        f"{result['episodes']} episodes, {result['minutes']:.1f} simulated minutes, "
        f"{result['events']} events, seed {result['seed']}, weights {result['settings']['weights']}",
        f"{'predictor':<10} {'events':>6} {'recall@1s':>10} {'recall@2s':>10} {'95 % interval @2s':>18} "
        f"{'false/min':>10} {'median lead':>12}",
    ]
    for name, r in result["predictors"].items():
        lead = "-" if r["median_lead_s"] is None else f"{r['median_lead_s']:.2f} s"
        ci = (r.get("recall_interval") or {}).get("2s")
        interval = "-" if ci is None else f"{100 * ci[0]:.1f}-{100 * ci[1]:.1f} %"
        lines.append(
            f"{name:<10} {r['events']:>6} {_pct(r['recall']['1s']):>10} {_pct(r['recall']['2s']):>10} "
            f"{interval:>18} {r['false_alarms_per_min']:>10.2f} {lead:>12}"
        )
    for name, r in result["predictors"].items():
        lines += [
            "",
            f"{name} curve ({r['sweep']}):",
            f"{r['sweep']:>10} {'recall@1s':>10} {'recall@2s':>10} {'false/min':>10}",
        ]
        for point in r["curve"]:
            lines.append(
                f"{point['threshold']:>10.2f} {_pct(point['recall']['1s']):>10} "
                f"{_pct(point['recall']['2s']):>10} {point['false_alarms_per_min']:>10.2f}"
            )
    names = list(result["predictors"])
    lines += [
        "",
        "best recall@2s within a false-alarm budget:",
        f"{'false/min':>10} " + " ".join(f"{n:>8}" for n in names),
    ]
    for row in zip(*(result["predictors"][n]["at_budgets"] for n in names)):
        lines.append(
            f"{row[0]['false_alarms_per_min']:>10g} " + " ".join(f"{_pct(b['recall']):>8}" for b in row)
        )
    lines += [
        "",
        "calibration (MNN risk): bin, warnings, mean risk, share followed by a real conflict within 5 s",
    ]
    for b in result["calibration"]:
        mean = "-" if b["mean_risk"] is None else f"{b['mean_risk']:.3f}"
        share = "-" if b["followed"] is None else f"{b['followed']:.3f}"
        lines.append(f"[{b['bin'][0]:.1f}, {b['bin'][1]:.1f}) {b['warnings']:>9} {mean:>8} {share:>8}")
    m = result.get("surrogate") or {}
    if m.get("samples"):
        lines += [
            "",
            f"the real conflicts' samples ({m['samples']}): TTC median {m['ttc_median']:.2f} s, DRAC median "
            f"{m['drac_median']:.2f} m/s2 ({_pct(m['drac_above_critical'])} above 3.35), PET median "
            f"{m['pet_median']:.2f} s ({_pct(m['pet_below_1s'])} below 1 s)",
        ]
    return "\n".join(lines)


def plot_curves(result: dict, path: str) -> None:
    """Recall at 2 s (and 1 s, dashed) against false alarms per minute, one line per predictor (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roguesim.predictor.atomic_files import atomic_path

    fig, ax = plt.subplots(figsize=(7, 4.5))
    colours = {"mnn": "tab:green", "cv": "tab:blue"}
    for name, r in result["predictors"].items():
        fa = [p["false_alarms_per_min"] for p in r["curve"]]
        for lead, style in (("2s", "-o"), ("1s", "--")):
            rec = [np.nan if p["recall"][lead] is None else 100 * p["recall"][lead] for p in r["curve"]]
            ax.plot(
                fa,
                rec,
                style,
                color=colours.get(name),
                markersize=3,
                label=f"{name}, {lead} lead ({r['sweep']})",
            )
    ax.set_xlabel("false alarms per simulated minute")
    ax.set_ylabel("recall [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        f"conflict warnings: {result['events']} events, {result['minutes']:.0f} min, seed {result['seed']}"
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
