"""`roguesim stats`: the realism report of a dataset, an NGSIM file or freshly simulated episodes."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from roguesim.errors import RoguesimError

NGSIM_SPEED_LIMIT = 65 * 0.44704  # US-101 (Hollywood Freeway) limit, 65 mph [m/s]
FEET = 0.3048  # [m]
NGSIM_CLASSES = {1: "motorcycle", 2: "auto", 3: "truck"}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `stats` and its options."""
    p = subparsers.add_parser(
        "stats",
        help="realism report: speeds, headways, lane changes, lateral noise, conflicts, rogue signatures",
        description="Print the realism report of traffic: speeds over time, headways by speed band, "
        "lane-change rates, lane use by class, lateral noise, crash and near-miss rates by behaviour and "
        "each rogue behaviour's signature. The source is a generated dataset (--data), an NGSIM "
        "trajectory file (--ngsim), or N episodes simulated on the spot (--episodes), which also "
        "checks the scenario's realism targets (met/missed).",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="DIR", help="a dataset written by `roguesim generate`")
    src.add_argument("--ngsim", metavar="FILE", help="an NGSIM trajectory CSV (e.g. US-101)")
    src.add_argument(
        "--episodes", type=int, metavar="N", help="simulate N default episodes (ego on autopilot)"
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first episode seed with --episodes")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="episode length with --episodes")
    p.add_argument("--rogues-off", action="store_true", help="with --episodes: no rogue vehicles")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="also draw speeds over time and headway histograms")
    p.set_defaults(func=run)


# ----- sources -------------------------------------------------------------------------------------


def simulate(episodes: int, seed: int = 0, duration: float = 60.0, rogues: bool = True, **config: Any):
    """Run `episodes` default episodes (ego on autopilot); returns (Trajectories, extras)."""
    from roguesim import envs
    from roguesim.realism import Trajectories

    cfg = {
        "ego_autopilot": True,
        "terminate_on_ego_crash": False,
        "prediction": False,
        "duration": duration,
        **config,
    }
    if not rogues:
        cfg["rogue_vehicles_count"] = 0
    cols: dict[str, list] = {k: [] for k in ("episode", "time", "id", "x", "y", "speed", "lane", "len")}
    cols.update(cls=[], beh=[], crashed=[], desired=[])
    cutins, cutins_refused = 0, 0
    env = envs.RogueHighwayEnv(config=cfg)
    limit = float(env.config["speed_limit"])
    try:
        for e in range(episodes):
            env.reset(seed=seed + e)
            done = False
            while True:
                snap = envs.traffic_snapshot(env)
                n = len(snap)
                cols["episode"].append(np.full(n, e))
                cols["time"].append(np.full(n, snap.time))
                cols["id"].append(snap.vehicle_id)
                cols["x"].append(snap.x)
                cols["y"].append(snap.y)
                cols["speed"].append(snap.speed)
                cols["lane"].append(snap.lane)
                cols["len"].append(snap.length)
                cols["cls"].append(snap.vehicle_class)
                cols["beh"].append(snap.behaviour)
                cols["crashed"].append(snap.crashed)
                cols["desired"].append(desired_speeds(env))
                if done:
                    break
                _, _, terminated, truncated, info = env.step(1)
                for event in info["cut_ins"]:
                    cutins += 1
                    cutins_refused += not event["mobil_accepts"]
                done = terminated or truncated
    finally:
        env.close()
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    traj = Trajectories(
        dt=1.0 / cfg.get("simulation_frequency", env.config["simulation_frequency"]),
        speed_limit=limit,
        episode=cat["episode"],
        time=cat["time"],
        vehicle_id=cat["id"],
        x=cat["x"],
        y=cat["y"],
        speed=cat["speed"],
        lane=cat["lane"],
        length=cat["len"],
        vehicle_class=cat["cls"].astype(str),
        behaviour=np.where(cat["beh"].astype(str) == "ego", "normal", cat["beh"].astype(str)),
        crashed=cat["crashed"],
        desired_speed=cat["desired"],
    )
    hours = float(np.sum(traj.behaviour == "cutin") * traj.dt / 3600.0)
    return traj, {"cut_ins": cutins, "cut_ins_mobil_refused": cutins_refused, "cutin_vehicle_hours": hours}


def from_dataset(directory: str):
    """Trajectories of every episode in a `roguesim generate` dataset."""
    from roguesim import dataset
    from roguesim.realism import Trajectories

    episodes = dataset.list_episodes(directory)
    table = dataset.read_dataset(directory)
    col = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    need = ("episode", "time", "vehicle_id", "x", "y", "speed", "lane", "length", "crashed")
    missing = [n for n in need + ("vehicle_class", "behaviour") if n not in col]
    if missing:
        raise RoguesimError(f"{directory}: dataset has no column {missing[0]!r}")
    limit = _dataset_speed_limit(Path(directory))
    return Trajectories(
        dt=float(episodes[0].dt),
        speed_limit=limit,
        episode=col["episode"].astype(np.int64),
        time=col["time"].astype(float),
        vehicle_id=col["vehicle_id"].astype(np.int64),
        x=col["x"].astype(float),
        y=col["y"].astype(float),
        speed=col["speed"].astype(float),
        lane=col["lane"].astype(np.int64),
        length=col["length"].astype(float),
        vehicle_class=np.asarray(col["vehicle_class"]).astype(str),
        behaviour=np.asarray(col["behaviour"]).astype(str),
        crashed=col["crashed"].astype(bool),
    )


def _dataset_speed_limit(directory: Path) -> float:
    """The speed limit the dataset was generated with (the scenario's default when not recorded)."""
    from roguesim.envs.config import scenario_defaults
    from roguesim.generate import MANIFEST_NAME

    try:
        settings = json.loads((directory / MANIFEST_NAME).read_text(encoding="utf-8"))["settings"]
        return float(settings.get("env_config", {}).get("speed_limit", scenario_defaults()["speed_limit"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return float(scenario_defaults()["speed_limit"])


NGSIM_COLUMNS = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_length", "v_Vel", "v_Class", "Lane_ID")


def _ngsim_columns(file: Path) -> dict[str, list[str]]:
    """The columns the report needs from a comma-separated NGSIM file with a header row."""
    import csv

    from roguesim.predictor.errors import PredictorError

    try:
        with open(file, newline="", encoding="utf-8-sig") as fh:
            rows = csv.reader(fh)
            header = [h.strip().lower() for h in next(rows, [])]
            missing = [c for c in NGSIM_COLUMNS if c.lower() not in header]
            if missing:
                raise PredictorError(f"{file}: column {missing[0]!r} missing (needed by the realism report)")
            wanted = list(NGSIM_COLUMNS) + (["Location"] if "location" in header else [])
            index = [header.index(c.lower()) for c in wanted]
            out: dict[str, list[str]] = {c: [] for c in wanted}
            for line, row in enumerate(rows, start=2):
                if not row:
                    continue
                if len(row) <= max(index):
                    raise PredictorError(f"{file}: line {line}: {len(row)} fields, expected {max(index) + 1}")
                for c, i in zip(wanted, index):
                    out[c].append(row[i])
    except UnicodeDecodeError:
        raise PredictorError(f"{file}: not a text file") from None
    if not out["Vehicle_ID"]:
        raise PredictorError(f"{file}: no data rows")
    return out


def from_ngsim(path: str):
    """Trajectories of an NGSIM file (feet converted to metres; Local_Y is the front bumper)."""
    from roguesim.predictor.errors import PredictorError
    from roguesim.realism import Trajectories

    file = Path(path)
    if not file.is_file():
        raise PredictorError(f"NGSIM file {file} does not exist")
    columns = _ngsim_columns(file)

    def num(name: str) -> np.ndarray:
        try:
            return np.array(columns[name], dtype=float)
        except ValueError:
            bad = next(v for v in columns[name] if not _is_number(v))
            raise PredictorError(f"{file}: column {name!r}: {bad!r} is not a number") from None

    location = np.array([c.strip() for c in columns.get("Location", [""] * len(columns["Vehicle_ID"]))])
    _, loc_code = np.unique(location, return_inverse=True)
    length = num("v_length") * FEET
    frame = num("Frame_ID").astype(np.int64)
    vehicle = num("Vehicle_ID").astype(np.int64)
    key = loc_code.astype(np.int64) * 10**12 + vehicle * 10**7 + frame
    _, keep = np.unique(key, return_index=True)  # repeated rows dropped, as load_ngsim does
    classes = np.array([NGSIM_CLASSES.get(int(c), "other") for c in num("v_Class")])
    return Trajectories(
        dt=0.1,
        speed_limit=NGSIM_SPEED_LIMIT,
        episode=loc_code[keep],
        time=frame[keep] * 0.1,
        vehicle_id=vehicle[keep],
        x=num("Local_Y")[keep] * FEET - length[keep] / 2,
        y=num("Local_X")[keep] * FEET,
        speed=num("v_Vel")[keep] * FEET,
        lane=num("Lane_ID").astype(np.int64)[keep] - 1,
        length=length[keep],
        vehicle_class=classes[keep],
        behaviour=np.full(keep.size, "ngsim"),
        crashed=np.zeros(keep.size, dtype=bool),
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def stopping_margins(
    speeds: tuple[float, ...] = (20.0, 25.0, 30.0),
) -> dict:
    """For every (follower class, standing class) pair and arrival speed: the bumper gap [m] at which
    a normal driver comes to rest behind a standing vehicle (negative: it hit it)."""
    from roguesim import envs
    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.drivers import HEAVY_MAX_SPEED, is_heavy

    env = envs.RogueHighwayEnv(
        config={
            "normal_vehicles_count": 1,
            "rogue_vehicles_count": 0,
            "ego_autopilot": True,
            "prediction": False,
            "lanes_count": 1,
            "duration": 1000,
        }
    )
    out = {}
    names = list(VEHICLE_CLASSES)
    try:
        for follower in names:
            for standing in names:
                for speed in speeds:
                    if is_heavy(VEHICLE_CLASSES[follower]) and speed > HEAVY_MAX_SPEED:
                        continue  # limited to 25 m/s
                    out[(follower, standing, speed)] = _stop_behind(env, follower, standing, speed)
    finally:
        env.close()
    return out


def _stop_behind(env, follower: str, standing: str, speed: float) -> float:
    """The bumper gap at which a `follower` arriving at `speed` comes to rest behind a standing
    `standing` (the ego); -1 if either crashed."""
    env.reset(seed=0)
    state = _place_rows(env, follower, standing, speed)
    for _ in range(int(60 / env.sim_dt)):
        env.road.act()
        env.road.step(env.sim_dt)
        distance, gap, other_speed, crashed = state()
        if crashed:
            return -1.0
        if other_speed < 0.01 and distance < 100:
            break
    return gap


def _place_rows(env, follower: str, standing: str, speed: float) -> Callable[[], tuple]:
    """The two vehicles placed for _stop_behind: row 0 (the autopilot ego) stands, the other row
    arrives; a reader of (centre distance, bumper gap, follower speed, any crash)."""
    import math

    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.drivers import driver_row
    from roguesim.envs.traffic_arrays import F, I

    road = env.road
    f, i = road.traffic.f, road.traffic.i
    other = int(road.traffic.alive_rows()[1])
    c = VEHICLE_CLASSES[standing]
    f[0, F.LENGTH], f[0, F.WIDTH], f[0, F.DIAG] = c.length, c.width, math.hypot(c.length, c.width)
    f[0, F.SPEED] = f[0, F.V0] = 0.0
    params = driver_row(
        np.random.default_rng(0),
        VEHICLE_CLASSES[follower],
        "normal",
        speed,
        env.config["rogue"],
        env.config["speed_limit"],
        road.geometry.lane_width,
    )
    road.add_vehicle(
        int(i[other, I.VID]), "normal", follower, 0, float(f[0, F.X]) - 400.0, speed, params, row=other
    )

    def state() -> tuple:
        distance = f[0, F.X] - f[other, F.X]
        gap = float(distance - (f[0, F.LENGTH] + f[other, F.LENGTH]) / 2)
        return distance, gap, f[other, F.SPEED], bool(i[0, I.CRASHED] or i[other, I.CRASHED])

    return state


# ----- targets -------------------------------------------------------------------------------------


def targets(rep: dict, extra: dict) -> list[tuple[str, float, str, bool]]:
    """(target, measured value, wanted, met) for the scenario's realism targets."""
    rows = []

    def add(name: str, value: float, wanted: str, ok: bool) -> None:
        rows.append((name, value, wanted, bool(ok) if not _nan(value) else False))

    hw = rep["normal_headway_above_15ms"]
    add("normal headway > 15 m/s: median [s]", hw["median"], "1.1-1.8", 1.1 <= hw["median"] <= 1.8)
    add(
        "normal headway > 15 m/s: share < 1 s",
        hw["share_below_1s"],
        "0.05-0.35",
        0.05 <= hw["share_below_1s"] <= 0.35,
    )
    if "stopping_min_margin" in extra:
        m = extra["stopping_min_margin"]
        add("stopping test: least gap at rest [m]", m, ">= 1", m >= 1.0)
    add(
        "heavy vehicles: share in leftmost lane",
        rep["heavy_leftmost_share"],
        "0",
        rep["heavy_leftmost_share"] == 0,
    )
    add(
        "heavy vehicles: 99.9th pct speed [m/s]",
        rep["heavy_max_speed"],
        "<= 25",
        rep["heavy_max_speed"] <= 25.01,
    )
    d = rep["lane_changes"]["normal_duration_median"]
    add("normal lane change: median duration [s]", d, "3-8", 3.0 <= d <= 8.0)
    add("start-up: least headway [s]", rep["startup_min_headway"], ">= 1", rep["startup_min_headway"] >= 1.0)
    sd = rep["normal_lateral_sd"]["median"]
    add("normal lane keeping: lateral SD [m]", sd, "0.10-0.20", 0.10 <= sd <= 0.20)
    r = rep["rogue"]
    if "speeding" in r:
        sp = r["speeding"]
        add(
            "speeding: free-flow share above limit",
            sp["free_flow_share_above_limit"],
            ">= 0.80",
            sp["free_flow_share_above_limit"] >= 0.8,
        )
        add(
            "speeding: free-flow mean / limit",
            sp["free_flow_mean_over_limit"],
            ">= 1.15",
            sp["free_flow_mean_over_limit"] >= 1.15,
        )
        add("speeding: heavy speeders", sp["heavy_speeders"], "0", sp["heavy_speeders"] == 0)
    if "zigzag" in r:
        z = r["zigzag"]
        add("zigzag: lateral SD [m]", z["lateral_sd_median"], ">= 0.3", z["lateral_sd_median"] >= 0.3)
        add("zigzag: p95 lateral accel [m/s2]", z["lateral_accel_p95"], "<= 2", z["lateral_accel_p95"] <= 2.0)
    if "cutin" in r:
        if "cut_ins" in extra and extra.get("cutin_vehicle_hours"):
            rate = extra["cut_ins"] / extra["cutin_vehicle_hours"]
            add("cut-in: cut-ins per cut-in vehicle-hour", rate, "<= 60", rate <= 60)
        if extra.get("cut_ins"):
            share = extra["cut_ins_mobil_refused"] / extra["cut_ins"]
            add("cut-in: share into gaps MOBIL refuses", share, "1", share == 1.0)
    if "tailgating" in r:
        t = r["tailgating"]
        add("tailgating: median headway [s]", t["headway_median"], "<= 0.9", t["headway_median"] <= 0.9)
        add("tailgating: share under 0.5 s", t["share_below_0_5s"], ">= 0.10", t["share_below_0_5s"] >= 0.1)
    nm = rep["near_misses_made_per_vehicle_km"]
    if not _nan(nm["rogue"]):
        ratio = nm["rogue"] / nm["normal"] if nm["normal"] > 0 else float("inf")
        add("near-misses per vehicle-km: rogue / normal", ratio, ">= 5", ratio >= 5)
    add(
        "crashed vehicles per episode",
        rep["crashes_per_episode"],
        "<= 0.2 (rogues off: 0)",
        rep["crashes_per_episode"] <= (0.2 if not _nan(nm["rogue"]) else 0.0),
    )
    w = rep["worst_window_share_below_1ms"]
    add("worst 10 s: share of vehicles below 1 m/s", w, "<= 0.03", w <= 0.03)
    if "normal_speed_over_desired" in rep:
        v = rep["normal_speed_over_desired"]
        add("normal drivers: mean speed / desired", v, ">= 0.90", v >= 0.9)
    return rows


def _nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


# ----- output --------------------------------------------------------------------------------------


def _f(value: Any, digits: int = 2) -> str:
    if value is None or _nan(value):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.{digits}f}"


def format_report(rep: dict, title: str, target_rows: list | None = None) -> str:
    """The report as aligned text tables."""
    lines = [title, ""]
    lines.append(
        f"{rep['vehicles']} vehicles, {_f(rep['vehicle_km'], 1)} vehicle-km, "
        f"{_f(rep['vehicle_hours'], 2)} vehicle-hours; speed limit {_f(rep['speed_limit'], 1)} m/s; "
        f"mean speed {_f(rep['mean_speed'], 1)} m/s"
    )
    lines += ["", "speeds over time (10 s windows)", f"  {'from [s]':>8} {'mean [m/s]':>10} {'< 1 m/s':>8}"]
    for w in rep["speed_over_time"]:
        lines.append(f"  {w['start']:8.0f} {_f(w['mean_speed'], 1):>10} {_f(w['share_below_1ms'], 3):>8}")
    lines.append(f"  worst 10 s of any episode: {_f(rep['worst_window_share_below_1ms'], 3)} below 1 m/s")
    if "normal_speed_over_desired" in rep:
        lines.append(
            f"  normal drivers' mean speed / desired speed: {_f(rep['normal_speed_over_desired'], 3)}"
        )
    lines += [
        "",
        "time headways of normal cars (front to front) by speed band",
        f"  {'band [m/s]':>10} {'samples':>8} {'median':>7} {'< 1 s':>6} {'< 0.5 s':>7}",
    ]
    for b in rep["headways_normal_cars"]:
        lo, hi = b["band"]
        band = f"{lo:g}-{hi:g}" if hi is not None else f">= {lo:g}"
        lines.append(
            f"  {band:>10} {b['samples']:8d} {_f(b['median']):>7} {_f(b['share_below_1s']):>6} "
            f"{_f(b['share_below_0_5s']):>7}"
        )
    lc = rep["lane_changes"]
    lines += [
        "",
        "lane changes",
        f"  all: {_f(lc['all']['per_vehicle_km'], 3)} per vehicle-km, {_f(lc['all']['per_vehicle_hour'], 1)} "
        f"per vehicle-hour; normal: {_f(lc['normal']['per_vehicle_km'], 3)} per vehicle-km, median "
        f"lateral move {_f(lc['normal_duration_median'], 1)} s",
    ]
    lines += ["", "lane use (share of time; lane 0 = leftmost)"]
    for group, use in rep["lane_use"].items():
        lines.append(f"  {group:>6}: " + "  ".join(f"{lane}: {_f(share)}" for lane, share in use.items()))
    lines.append(f"  heavy vehicles' 99.9th percentile speed: {_f(rep['heavy_max_speed'], 1)} m/s")
    sd = rep["normal_lateral_sd"]
    lines += [
        "",
        f"lane keeping: lateral SD median {_f(sd['median'], 3)} m over {sd['stays']} stays",
        f"start-up: least time headway {_f(rep['startup_min_headway'])} s",
    ]
    lines += [
        "",
        "crashes and near-misses (TTC < 1.5 s) by behaviour",
        f"  {'behaviour':>10} {'vehicles':>8} {'veh-km':>8} {'crashes':>7} {'/veh-h':>7} "
        f"{'near-misses made':>16} {'/veh-km':>8} {'involved /veh-km':>16}",
    ]
    for b, v in rep["by_behaviour"].items():
        lines.append(
            f"  {b:>10} {v['vehicles']:8d} {_f(v['vehicle_km'], 1):>8} {v['crashes']['count']:7d} "
            f"{_f(v['crashes']['per_vehicle_hour'], 3):>7} {v['near_misses_made']['count']:16d} "
            f"{_f(v['near_misses_made']['per_vehicle_km'], 3):>8} "
            f"{_f(v['near_misses_involved']['per_vehicle_km'], 3):>16}"
        )
    lines.append(f"  crashed vehicles per episode: {_f(rep['crashes_per_episode'], 3)}")
    if rep["rogue"]:
        lines += ["", "rogue signatures"]
        for name, sig in rep["rogue"].items():
            lines.append(f"  {name}: " + ", ".join(f"{k} {_f(v, 3)}" for k, v in sig.items()))
    if target_rows:
        lines += ["", "targets", f"  {'target':<44} {'measured':>9} {'wanted':>22}  met"]
        for name, value, wanted, ok in target_rows:
            lines.append(f"  {name:<44} {_f(value, 3):>9} {wanted:>22}  {'met' if ok else 'MISSED'}")
    return "\n".join(lines)


def plot_report(rep: dict, traj, path: str) -> None:
    """Speeds over time and the headway histogram of normal cars above 15 m/s, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roguesim.plots import check_plot_path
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


def desired_speeds(env) -> np.ndarray:
    """Every vehicle's desired speed [m/s] in snapshot order (NaN where a vehicle has none)."""
    from roguesim.envs.traffic_arrays import F

    road = env.unwrapped.road
    return road.traffic.f[road.traffic.alive_rows(), F.V0].copy()


def run(args: argparse.Namespace) -> None:
    """Print the realism report of the chosen source (and the targets of simulated traffic)."""
    from roguesim.realism import report

    extra: dict = {}
    if args.plot:
        from roguesim.plots import check_plot_path

        check_plot_path(args.plot)
    if args.episodes is not None:
        if args.episodes < 1:
            raise RoguesimError(f"--episodes {args.episodes}: expected at least 1")
        if not args.duration > 0:
            raise RoguesimError(f"--duration {args.duration}: expected a positive number of seconds")
        traj, extra = simulate(args.episodes, args.seed, args.duration, rogues=not args.rogues_off)
        margins = stopping_margins()
        extra["stopping_min_margin"] = min(margins.values())
        title = (
            f"realism report: {args.episodes} simulated episodes x {args.duration:g} s from seed {args.seed}"
            + (", rogues off" if args.rogues_off else "")
        )
    elif args.data is not None:
        traj = from_dataset(args.data)
        title = f"realism report: dataset {args.data}"
    else:
        traj = from_ngsim(args.ngsim)
        title = f"realism report: NGSIM file {args.ngsim}"
    rep = report(traj)
    rows = targets(rep, extra) if args.ngsim is None else None
    if args.json:
        out = dict(rep, extra=extra)
        if rows is not None:
            out["targets"] = [{"target": n, "measured": v, "wanted": w, "met": ok} for n, v, w, ok in rows]
        print(json.dumps(out, indent=1, default=_plain))
    else:
        print(format_report(rep, title, rows))
    if args.plot:
        plot_report(rep, traj, args.plot)


def _plain(value: Any) -> Any:
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    number = float(value)
    return None if math.isnan(number) or math.isinf(number) else number
