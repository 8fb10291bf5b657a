"""Eclipse SUMO's speed on a scenario like roguesim's, for a SUMO column beside benchmarks/env_bench.py.

    python benchmarks/sumo_bench.py [--vehicles 100 1000 10000] [--steps 400] [--repeats 3] [--venv PATH]

or, from Python (benchmarks/ on sys.path): `sumo_rates([100, 1000, 10000], steps=400, repeats=3)`, which
returns {n: vehicle-updates/s} or None.

SUMO is not a dependency of roguesim. On first use this file makes a virtual environment of its own
(~/.cache/roguesim/sumo-venv, under $XDG_CACHE_HOME when set; $ROGUESIM_SUMO_VENV or --venv choose
another), pip-installs eclipse-sumo and libsumo (SUMO_VERSION, about 800 MB) into it and runs itself there
with --worker; the worker drives SUMO in-process through libsumo and hands its figures back as JSON.
When the install, the import or the run fails, one line says why and the SUMO column is skipped (None).

Scenario, as in env_bench.py's scaling table: 4 lanes 4 m wide, speed limit 30 m/s, step 0.05 s (20 Hz),
n vehicles on 1500 (n + 1) / 101 m of road (env_bench's 101 per 1500 m, its ego counted). The road is a
ring, so that the density holds without insertions or removals: a circle cut into edges of about
--edge-length m (1500 by default, at least two: netconvert makes no edge from a node to itself), joined
end to end without internal junction lanes (the ring is then exactly the sum of its edges, and no
junction imposes a turning speed). Every vehicle's route goes round the ring enough laps to outlast the
run, jam teleports are off and a collision only warns, so n vehicles stay on the road from the first
step to the last; the worker counts them every timed step and reports the least and most seen.

Why edges of about 1500 m rather than two half-rings: SUMO's cost per vehicle grows with the vehicles on
one lane; with 10,000 vehicles on two 74 km edges it ran about 4x slower than on 99 edges of 1500 m
(300 m edges: within 15% of 1500 m), and a SUMO network of a long motorway is not one edge either.

Vehicles: roguesim's normal-driver mix (envs/config.py, default_vehicle_mix): six classes from small car
to heavy truck with their lengths, widths, IDM a (accel) and b (decel), emergency braking and desired
speed as a fraction of the limit; roguesim draws that fraction uniformly in [lo, hi], SUMO 1.28 parses
no uniform() here, so it is normc with the same centre and bounds. carFollowModel IDM (delta 4, tau
0.85 s: roguesim's median time gap, minGap 2 m), laneChangeModel LC2013. No rogue behaviours, and no
lane ban or speed limiter for heavy vehicles. Vehicles start evenly spaced on each lane (lanes
staggered), inserted front first at the safe speed ("max"); the simulation steps until all are in
(a vehicle whose follower came in too fast waits until that one has slowed: one vehicle, about 50
steps, in one of the 10,000-vehicle runs), so the timed steps always hold all n.

Measurement, per n and repeat: a fresh simulation, the insertion, 40 untimed warm-up steps, then timed
windows of `steps` steps one after the other in the same simulation (the CLI times all three,
sumo_rates() only the one it returns):
  step           libsumo.simulationStep() alone (SUMO's own cost),
  getters        simulationStep(), vehicle.getIDList() and getPosition() + getSpeed() of every vehicle
                 (what a Python user writes first; sumo_rates() returns this by default),
  subscriptions  every vehicle subscribed once to position and speed, then simulationStep() and
                 vehicle.getAllSubscriptionResults(): the same data through SUMO's bulk interface, yet
                 slower here than the getters (it builds a dict of dicts every step).
Rate = n * steps / CPU seconds of the worker (time.process_time; SUMO runs in that process, one thread),
best of the repeats. Large n run fewer steps: steps = min(steps, max_vehicle_steps // n, at least 20),
1,000,000 vehicle-steps by default, i.e. 100 steps at 10,000 vehicles (5-10 s each window; that row
takes about 100 s with all three windows and 3 repeats, about 40 s through sumo_rates()).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

SUMO_VERSION = "1.28.0"  # eclipse-sumo and libsumo, pinned: the version these figures were measured with
PACKAGES = (f"eclipse-sumo=={SUMO_VERSION}", f"libsumo=={SUMO_VERSION}")
VENV_ENV = "ROGUESIM_SUMO_VENV"
MODES = ("step", "getters", "subscriptions")

LANES = 4
LANE_WIDTH = 4.0  # [m]
SPEED_LIMIT = 30.0  # [m/s]
STEP_LENGTH = 0.05  # [s]
WARMUP = 40  # untimed steps after insertion
MAX_INSERTION_STEPS = 400
MAX_VEHICLE_STEPS = 1_000_000  # per timed window; caps the steps of large n
_MARK = "SUMO_BENCH_JSON "  # prefix of the worker's result line (SUMO itself may print to stdout too)

# roguesim's classes (envs/config.py VEHICLE_CLASSES, default_vehicle_mix): name, share, SUMO vClass,
# length, width [m], IDM a, IDM b, emergency braking [m/s2], desired speed / limit (lo, hi).
_CLASSES = (
    ("small_car", 0.15, "passenger", 4.0, 1.8, 3.0, 3.0, 8.0, (0.85, 1.05)),
    ("car", 0.40, "passenger", 5.0, 2.0, 3.0, 3.0, 8.0, (0.85, 1.05)),
    ("suv", 0.20, "passenger", 5.4, 2.1, 2.6, 3.0, 8.0, (0.85, 1.00)),
    ("van", 0.10, "delivery", 6.0, 2.2, 2.0, 2.8, 7.0, (0.78, 0.92)),
    ("truck", 0.10, "truck", 10.0, 2.5, 1.2, 2.5, 6.0, (0.72, 0.83)),
    ("heavy_truck", 0.05, "trailer", 16.0, 2.6, 0.8, 2.0, 5.5, (0.70, 0.80)),
)


def default_venv() -> Path:
    """Where the SUMO virtual environment lives: $ROGUESIM_SUMO_VENV, else the user's cache folder."""
    if os.environ.get(VENV_ENV):
        return Path(os.environ[VENV_ENV]).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "roguesim" / "sumo-venv"


def sumo_rates(
    vehicles: Sequence[int],
    steps: int = 400,
    repeats: int = 3,
    venv: str | Path | None = None,
    reads: str = "getters",
) -> dict[int, float] | None:
    """SUMO's vehicle-updates/s per vehicle count (`reads`: one of MODES), or None when SUMO can't run."""
    if reads not in MODES:
        raise ValueError(f"reads must be one of {MODES}, not {reads!r}")
    report = run_sumo(vehicles, steps, repeats, venv, modes=(reads,))
    if report is None:
        return None
    return {int(n): r[reads]["rate"] for n, r in report["results"].items()}


def run_sumo(
    vehicles: Sequence[int],
    steps: int = 400,
    repeats: int = 3,
    venv: str | Path | None = None,
    edge_length: float = 1500.0,
    max_vehicle_steps: int = MAX_VEHICLE_STEPS,
    modes: Sequence[str] = MODES,
) -> dict | None:
    """The worker's full report (every mode, runs, vehicle counts), or None after one line saying why."""
    venv = Path(venv).expanduser() if venv is not None else default_venv()
    python = _ensure_venv(venv)
    if python is None:
        return None
    cmd = [str(python), str(Path(__file__).resolve()), "--worker", "--vehicles", *map(str, vehicles)]
    cmd += ["--steps", str(steps), "--repeats", str(repeats), "--edge-length", str(edge_length)]
    cmd += ["--max-vehicle-steps", str(max_vehicle_steps), "--modes", *modes]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    except (OSError, subprocess.TimeoutExpired) as e:
        return _skip(f"the SUMO worker did not finish ({e})")
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith(_MARK):
            report = json.loads(line[len(_MARK) :])
            if "error" in report:
                return _skip(f"the SUMO worker failed: {report['error']}")
            return report
    return _skip(f"the SUMO worker failed (exit {proc.returncode}): {_last_line(proc.stderr)}")


def _skip(reason: str) -> None:
    print(f"sumo_bench: {reason}; the SUMO column is skipped.", flush=True)
    return None


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "no message"


def _ensure_venv(venv: Path) -> Path | None:
    """The venv's python with SUMO_VERSION importable, making the venv and installing into it if need be."""
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    check = "import importlib.metadata as m, libsumo; print(m.version('eclipse-sumo'), m.version('libsumo'))"
    want = f"{SUMO_VERSION} {SUMO_VERSION}"
    if python.exists() and _output([str(python), "-c", check]) == want:
        return python
    print(f"sumo_bench: installing {' and '.join(PACKAGES)} into {venv} (first use, ~800 MB)", flush=True)
    try:
        if not python.exists():
            proc = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True, text=True)
            if proc.returncode:
                return _skip(f"could not create a virtual environment at {venv}: {_last_line(proc.stderr)}")
        pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *PACKAGES]
        proc = subprocess.run(pip, capture_output=True, text=True, timeout=1800)
    except (OSError, subprocess.TimeoutExpired) as e:
        return _skip(f"could not install SUMO into {venv} ({e})")
    if proc.returncode:
        return _skip(f"pip could not install {' '.join(PACKAGES)} into {venv}: {_last_line(proc.stderr)}")
    found = _output([str(python), "-c", check])
    if found != want:
        return _skip(f"libsumo does not import in {venv} after installing (found: {found or 'nothing'})")
    return python


def _output(cmd: list[str]) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return ""


# ---------------------------------------------------------------------------------------------------
# The worker: runs in the SUMO venv, so it imports libsumo and the sumo package only inside functions.


def _vtypes() -> str:
    types = []
    for name, _, vclass, length, width, a, b, emergency, (lo, hi) in _CLASSES:
        # normc(mean, dev, min, max): the centre and bounds of roguesim's uniform [lo, hi].
        factor = f"normc({(lo + hi) / 2:.4f},{(hi - lo) / 4:.4f},{lo},{hi})"
        types.append(
            f'<vType id="{name}" vClass="{vclass}" length="{length}" width="{width}" accel="{a}" '
            f'decel="{b}" emergencyDecel="{emergency}" tau="0.85" minGap="2.0" speedFactor="{factor}" '
            'carFollowModel="IDM" laneChangeModel="LC2013"/>'
        )
    return "\n".join(types)


def _write_scenario(folder: Path, n: int, edge_length: float, total_steps: int) -> tuple[Path, Path, int]:
    """Ring network and routes for n vehicles in `folder`; returns the net, the routes and the edge count."""
    import sumo

    ring = 1500.0 * (n + 1) / 101
    edges = max(2, round(ring / edge_length))
    radius = ring / (2 * math.pi)

    def point(angle: float) -> str:
        return f"{radius * math.cos(angle):.3f},{radius * math.sin(angle):.3f}"

    nodes, lines = [], []
    for j in range(edges):
        a0, a1 = 2 * math.pi * j / edges, 2 * math.pi * (j + 1) / edges
        x, y = point(a0).split(",")
        nodes.append(f'<node id="n{j}" x="{x}" y="{y}" type="priority"/>')
        shape = " ".join(point(a0 + (a1 - a0) * k / 16) for k in range(17))
        # The explicit length keeps the ring at its nominal size whatever the arc's polyline measures.
        lines.append(
            f'<edge id="e{j}" from="n{j}" to="n{(j + 1) % edges}" numLanes="{LANES}" speed="{SPEED_LIMIT}" '
            f'width="{LANE_WIDTH}" spreadType="center" length="{ring / edges:.3f}" shape="{shape}"/>'
        )
    (folder / "ring.nod.xml").write_text("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    (folder / "ring.edg.xml").write_text("<edges>\n" + "\n".join(lines) + "\n</edges>\n")
    net = folder / "ring.net.xml"
    netconvert = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
    cmd = [str(netconvert), "-n", str(folder / "ring.nod.xml"), "-e", str(folder / "ring.edg.xml")]
    cmd += ["-o", str(net), "--no-internal-links", "--no-turnarounds", "--no-warnings"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"netconvert failed: {_last_line(proc.stderr)}")

    # Laps enough for the whole run at 40 m/s (above any desired speed: at most 1.05 x 30 m/s), plus one.
    laps = math.ceil(total_steps * STEP_LENGTH * 40.0 / ring) + 1
    routes = [
        f'<route id="r{j}" edges="{" ".join(f"e{(j + k) % edges}" for k in range(laps * edges))}"/>'
        for j in range(edges)
    ]
    rou = folder / "ring.rou.xml"
    rou.write_text("<routes>\n" + _vtypes() + "\n" + "\n".join(routes) + "\n</routes>\n")
    return net, rou, edges


def _vehicle_types(n: int, rng: random.Random) -> list[str]:
    # Apportioned by largest remainder, then shuffled: the mix is exact at every n, as in roguesim.
    quotas = [(share * n, name) for name, share, *_ in _CLASSES]
    counts = {name: int(q) for q, name in quotas}
    rest = n - sum(counts.values())
    for _, name in sorted(quotas, key=lambda qn: qn[0] - int(qn[0]), reverse=True)[:rest]:
        counts[name] += 1
    types = [name for name, c in counts.items() for _ in range(c)]
    rng.shuffle(types)
    return types


def _populate(libsumo, n: int, edges: int, seed: int) -> None:
    """Adds n vehicles evenly spaced per lane, lanes staggered, the front ones first."""
    edge_len = libsumo.lane.getLength("e0_0")
    per_lane = math.ceil(n / LANES)
    spacing = edges * edge_len / per_lane
    types = _vehicle_types(n, random.Random(seed))
    # Front first: a vehicle inserted behind one already there gets a speed safe for that gap, while one
    # inserted ahead of a later one can block it (SUMO then holds back the rest of that edge's queue).
    for i in reversed(range(n)):
        lane = i % LANES
        s = (i // LANES) * spacing + lane * spacing / LANES
        j = min(int(s // edge_len), edges - 1)
        libsumo.vehicle.add(
            f"v{i}",
            f"r{j}",
            types[i],
            depart="now",
            departLane=str(lane),
            departPos=f"{s - j * edge_len:.3f}",
            departSpeed="max",
        )


def _window(libsumo, mode: str, steps: int) -> dict:
    """Times `steps` steps of one mode; counts the vehicles and collisions at every step."""
    step, veh, sim = libsumo.simulationStep, libsumo.vehicle, libsumo.simulation
    low, high, collisions = math.inf, 0, 0
    start = time.process_time()
    for _ in range(steps):
        step()
        if mode == "getters":
            ids = veh.getIDList()
            positions = [veh.getPosition(v) for v in ids]
            speeds = [veh.getSpeed(v) for v in ids]
            count = min(len(positions), len(speeds))
        elif mode == "subscriptions":
            count = len(veh.getAllSubscriptionResults())
        else:
            count = veh.getIDCount()
        low, high = min(low, count), max(high, count)
        collisions += sim.getCollidingVehiclesNumber()
    elapsed = time.process_time() - start
    return {"cpu_s": elapsed, "min_vehicles": low, "max_vehicles": high, "collisions": collisions}


def _measure(
    n: int, steps: int, repeats: int, edge_length: float, modes: Sequence[str], seed: int = 0
) -> dict:
    import libsumo

    modes = [mode for mode in MODES if mode in modes]  # subscriptions last: once made they cost every step
    wall = time.perf_counter()
    runs: dict[str, list[dict]] = {mode: [] for mode in modes}
    inserting_most, end_speeds, arrived = 0, [], 0
    with tempfile.TemporaryDirectory(prefix="sumo_bench_") as tmp:
        total = MAX_INSERTION_STEPS + WARMUP + len(modes) * steps
        net, rou, edges = _write_scenario(Path(tmp), n, edge_length, total)
        for r in range(repeats):
            libsumo.start(
                ["sumo", "-n", str(net), "-r", str(rou), "--step-length", str(STEP_LENGTH)]
                + ["--seed", str(seed + r), "--no-step-log", "--no-warnings", "--duration-log.disable"]
                # Nothing leaves or joins the ring: no jam teleports, a collision only warns.
                + ["--time-to-teleport", "-1", "--collision.action", "warn"]
            )
            try:
                _populate(libsumo, n, edges, seed + r)
                # A vehicle whose follower came in too fast for it waits until that one has slowed.
                inserting = 0
                while libsumo.vehicle.getIDCount() < n or inserting == 0:
                    if inserting == MAX_INSERTION_STEPS:
                        raise RuntimeError(f"{n - libsumo.vehicle.getIDCount()} of {n} vehicles not inserted")
                    libsumo.simulationStep()
                    inserting += 1
                for _ in range(WARMUP):
                    libsumo.simulationStep()
                for mode in modes:
                    if mode == "subscriptions":
                        wanted = (libsumo.constants.VAR_POSITION, libsumo.constants.VAR_SPEED)
                        for v in libsumo.vehicle.getIDList():
                            libsumo.vehicle.subscribe(v, wanted)
                    run = _window(libsumo, mode, steps)
                    run["rate"] = n * steps / run["cpu_s"]
                    runs[mode].append(run)
                inserting_most = max(inserting_most, inserting)
                end_speeds += [libsumo.vehicle.getSpeed(v) for v in libsumo.vehicle.getIDList()]
                arrived += libsumo.simulation.getArrivedNumber()
            finally:
                libsumo.close()
    result = {"steps": steps, "edges": edges, "ring_m": 1500.0 * (n + 1) / 101, "runs": runs}
    for mode in modes:
        best = max(runs[mode], key=lambda run: run["rate"])
        result[mode] = {"rate": best["rate"], "cpu_s": best["cpu_s"]}
    every = [run for mode in modes for run in runs[mode]]
    result["min_vehicles"] = min(run["min_vehicles"] for run in every)
    result["max_vehicles"] = max(run["max_vehicles"] for run in every)
    result["collisions"] = sum(run["collisions"] for run in every)
    result["arrived"] = arrived  # vehicles that reached the end of their route: none, on the ring
    result["insertion_steps"] = inserting_most
    result["mean_speed_end"] = sum(end_speeds) / max(len(end_speeds), 1)
    result["wall_s"] = time.perf_counter() - wall
    return result


def _worker(args: argparse.Namespace) -> int:
    try:
        import libsumo

        results = {}
        for n in args.vehicles:
            steps = min(args.steps, max(20, args.max_vehicle_steps // n))
            results[str(n)] = _measure(n, steps, args.repeats, args.edge_length, args.modes)
        report = {
            "sumo_version": libsumo.getVersion()[1],
            "python": sys.version.split()[0],
            "results": results,
        }
    except Exception as e:  # reported to the caller as one line, not a traceback
        print(_MARK + json.dumps({"error": f"{type(e).__name__}: {e}"}), flush=True)
        return 1
    print(_MARK + json.dumps(report), flush=True)
    return 0


def _print_table(report: dict, repeats: int) -> None:
    print(
        f"{report['sumo_version']} via libsumo in-process (Python {report['python']}), 4-lane ring, "
        f"{1 / STEP_LENGTH:g} Hz, IDM + LC2013, roguesim's vehicle mix; best of {repeats}, CPU time"
    )
    print(
        f"{'vehicles':>8} {'steps':>6} {'edges':>5} {'reads':<13} {'steps/s':>9} "
        f"{'vehicle-updates/s':>17} {'us/vehicle-step':>15}"
    )
    for n, r in report["results"].items():
        n = int(n)
        for mode in MODES:
            if mode not in r:
                continue
            rate = r[mode]["rate"]
            print(
                f"{n:8d} {r['steps']:6d} {r['edges']:5d} {mode:<13} {rate / n:9.1f} {rate:17,.0f} "
                f"{1e6 / rate:15.2f}"
            )
    print(
        "vehicles in the timed steps (least-most), collisions, mean speed at the end, steps to insert (most):"
    )
    for n, r in report["results"].items():
        print(
            f"{int(n):8d}: {r['min_vehicles']}-{r['max_vehicles']}, {r['collisions']} collisions, "
            f"{r['mean_speed_end']:.1f} m/s, {r['insertion_steps']}, {r['wall_s']:.0f} s wall"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--steps", type=int, default=400, help="timed steps per window (fewer for large n)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--venv", help=f"SUMO virtual environment (default: ${VENV_ENV} or the cache)")
    parser.add_argument("--edge-length", type=float, default=1500.0, help="ring edges' length [m]")
    parser.add_argument("--max-vehicle-steps", type=int, default=MAX_VEHICLE_STEPS)
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="what to time")
    parser.add_argument("--json", action="store_true", help="print the full report as JSON")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        sys.exit(_worker(args))
    report = run_sumo(
        args.vehicles,
        args.steps,
        args.repeats,
        args.venv,
        args.edge_length,
        args.max_vehicle_steps,
        args.modes,
    )
    if report is None:
        sys.exit(1)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        _print_table(report, args.repeats)


if __name__ == "__main__":
    main()
