"""The NumPy oracle of one traffic tick (tests/traffic_oracle.py) equals the compiled kernels.

States come from seeded runs of the scenario on the array engine (a default mix, an external ego,
cut-in and tailgating rogues, heavy trucks) and from hand-made edits of them that force the rare
branches: aborted lane changes, merge conflicts, the right-lookahead veto, heavy vehicles and lane 0,
slow drivers, cut-ins (taken, refused, committed, ended), overlapping bodies, wrecks and ties in x.
Every comparison runs decide, move and collide on copies of one state with both engines and checks
the tables after each of them: floats to rounding, ints and cut-in events exactly.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
import traffic_oracle as reference

from roguesim.envs import RogueHighwayEnv
from roguesim.envs import traffic_kernels as kernels
from roguesim.envs.drivers import CUTIN_FOLLOWER_BRAKING, move_duration
from roguesim.envs.traffic_arrays import K_CUTIN, KIND_CODE, N_EVENT, E, F, I
from roguesim.envs.traffic_kernels import ABORT_DURATION

RTOL, ATOL = 1e-12, 1e-9  # one tick: the engines differ only by rounding (NumPy's vs libm's sin, pow)
WARMUP, SAMPLES, EVERY = 150, 50, 3  # env steps before the first state kept; states kept; steps apart
F_NAMES = {v: f"F.{k}" for k, v in zip(F._fields, F)}
I_NAMES = {v: f"I.{k}" for k, v in zip(I._fields, I)}
EVENT_EXACT = [E.ROW, E.FROM, E.TO, E.FOLLOWER]  # rows and lanes; the gaps and braking are floats
EVENT_FLOAT = [E.GAP_FRONT, E.GAP_REAR, E.BRAKING]

SCENARIOS: dict[str, dict] = {
    "default": {},  # 80 normal vehicles, 20 rogues of all four behaviours, the whole class mix
    "external_ego": {"ego_autopilot": False},  # row 0 stepped by highway-env: I.EXTERNAL 1, I.HUMAN 0
    "cutin": {
        "rogue_vehicles_count": 60,
        "rogue": {"behaviours": {"cutin": 1.0}, "cutin": {"rate": 1.0}},
    },
    "tailgating_heavy": {
        "rogue_vehicles_count": 40,
        "rogue": {"behaviours": {"tailgating": 1.0, "zigzag": 0.3}},
        "vehicle_mix": {"car": 0.3, "truck": 0.35, "heavy_truck": 0.35},
    },
}


@dataclass
class Scene:
    """States of one scenario run, and its road and tick."""

    states: list[tuple[np.ndarray, np.ndarray]]
    lanes: int
    width: float
    dt: float


@dataclass
class Tick:
    """The tables after each stage of one tick, and what the stages returned."""

    n_events: int
    events: np.ndarray
    decided: tuple[np.ndarray, np.ndarray]
    moved: tuple[np.ndarray, np.ndarray]
    collided: tuple[np.ndarray, np.ndarray]
    n_crashed: int


def simulate(config: dict, seed: int) -> Scene:
    """Run the scenario on the array engine and keep copies of its tables every EVERY steps."""
    env = RogueHighwayEnv(
        config={
            "ego_autopilot": True,
            "prediction": False,
            "terminate_on_ego_crash": False,
            **config,
        }
    )
    env.reset(seed=seed)
    states = []
    for step in range(WARMUP + SAMPLES * EVERY):
        env.step(1)  # IDLE for the external ego; ignored on autopilot
        if step >= WARMUP and (step - WARMUP) % EVERY == 0:
            states.append((env.road.traffic.f.copy(), env.road.traffic.i.copy()))
    geometry = env.road.geometry
    scene = Scene(states, geometry.lanes, geometry.lane_width, env.sim_dt)
    env.close()
    return scene


@pytest.fixture(scope="module")
def scenes() -> dict[str, Scene]:
    return {name: simulate(config, seed) for seed, (name, config) in enumerate(SCENARIOS.items(), start=3)}


def run_tick(engine, f: np.ndarray, i: np.ndarray, lanes: int, width: float, dt: float) -> Tick:
    """decide, move and collide of `engine` (kernels or reference) on copies of (f, i)."""
    f, i = f.copy(), i.copy()
    events = np.zeros((f.shape[0], N_EVENT))
    n = engine.decide(f, i, lanes, width, events)
    decided = (f.copy(), i.copy())
    engine.move(f, i, lanes, width, dt)
    moved = (f.copy(), i.copy())
    crashed = engine.collide(f, i, dt)
    return Tick(int(n), events[:n].copy(), decided, moved, (f, i), int(crashed))


def assert_tables(got: tuple, want: tuple, what: str, rtol: float = RTOL, atol: float = ATOL) -> None:
    """Float tables close, int tables equal; a failure names the first differing row and column."""
    (fk, ik), (fr, ir) = got, want
    close = np.isclose(fk, fr, rtol=rtol, atol=atol)
    if not close.all():
        r, c = np.argwhere(~close)[0]
        pytest.fail(
            f"{what}: {np.count_nonzero(~close)} floats differ, first row {r} {F_NAMES[c]}: "
            f"kernel {fk[r, c]!r}, reference {fr[r, c]!r}"
        )
    same = ik == ir
    if not same.all():
        r, c = np.argwhere(~same)[0]
        pytest.fail(
            f"{what}: {np.count_nonzero(~same)} ints differ, first row {r} {I_NAMES[c]}: "
            f"kernel {ik[r, c]}, reference {ir[r, c]}"
        )


def compare(f: np.ndarray, i: np.ndarray, lanes: int, width: float, dt: float, what: str) -> Tick:
    """One tick with both engines from (f, i), asserted equal stage by stage; returns the kernel's."""
    k = run_tick(kernels, f, i, lanes, width, dt)
    r = run_tick(reference, f, i, lanes, width, dt)
    assert k.n_events == r.n_events, f"{what}: cut-in events"
    np.testing.assert_array_equal(k.events[:, EVENT_EXACT], r.events[:, EVENT_EXACT], err_msg=what)
    np.testing.assert_allclose(k.events[:, EVENT_FLOAT], r.events[:, EVENT_FLOAT], RTOL, ATOL, err_msg=what)
    assert_tables(k.decided, r.decided, f"{what}, after decide")
    assert_tables(k.moved, r.moved, f"{what}, after move")
    assert_tables(k.collided, r.collided, f"{what}, after collide")
    assert k.n_crashed == r.n_crashed, f"{what}: rows crashed"
    return k


def branches(f: np.ndarray, i: np.ndarray, tick: Tick) -> set[str]:
    """The decision branches one tick took, read off the tables before and after decide."""
    fd, idd = tick.decided
    decided = (i[:, I.ALIVE] == 1) & (i[:, I.EXTERNAL] == 0) & (i[:, I.CRASHED] == 0)
    t = f[:, F.CLOCK]
    moving = t - f[:, F.MOVE_START] < f[:, F.MOVE_DUR]
    cutin = decided & (i[:, I.KIND] == K_CUTIN)
    started = decided & (fd[:, F.MOVE_START] == t) & (f[:, F.MOVE_START] != t)
    seen = {
        "cut-in": tick.n_events > 0,
        "cut-in refused": bool(np.any(cutin & (fd[:, F.CUT_NEXT] == t + 1.0))),
        "cut-in committed": bool(np.any(cutin & (i[:, I.CUTTING] == 1) & moving & (idd[:, I.CUTTING] == 1))),
        "cut-in ended": bool(np.any(cutin & (i[:, I.CUTTING] == 1) & (idd[:, I.CUTTING] == 0))),
        "cut-in move": bool(
            np.any(started & (fd[:, F.MOVE_DUR] >= fd[:, F.CUT_DUR]) & (idd[:, I.CUTTING] == 1))
        ),
        "lane change": bool(
            np.any(decided & (i[:, I.LANE] == i[:, I.TARGET]) & (idd[:, I.TARGET] != i[:, I.TARGET]))
        ),
        "abort": bool(np.any(started & moving & (fd[:, F.MOVE_DUR] >= ABORT_DURATION))),
        "decision due": bool(np.any(decided & (fd[:, F.TIMER] == 0.0) & (f[:, F.TIMER] > f[:, F.LC_DELAY]))),
        "tailgater": bool(np.any(decided & (f[:, F.LATE_B] > 0))),
        "heavy next to lane 0": bool(np.any(decided & (i[:, I.HEAVY] == 1) & (i[:, I.LANE] == 1))),
        "non-human row": bool(np.any((i[:, I.ALIVE] == 1) & (i[:, I.HUMAN] == 0))),
    }
    return {name for name, hit in seen.items() if hit}


def emergency_braking(f: np.ndarray, i: np.ndarray, lanes: int, width: float) -> bool:
    """Whether the emergency layer brakes some deciding row harder than IIDM behind its leader."""
    members = kernels.lane_members(f, i, lanes, width)
    for r in np.flatnonzero((i[:, I.ALIVE] == 1) & (i[:, I.EXTERNAL] == 0) & (i[:, I.CRASHED] == 0)):
        lead = kernels.neighbours(f, members, i[r, I.LANE], r)[0]
        if lead < 0 or f[r, F.SPEED] <= f[lead, F.SPEED]:
            continue
        v, v0 = max(f[r, F.SPEED], 0.0), max(f[r, F.V0], 1e-2)
        z = kernels.gap_ratio(f, r, v, f[lead, F.SPEED], kernels.bumper_gap(f, r, lead))
        if kernels.idm(f, r, r, lead) < kernels.iidm(v, v0, z, f[r, F.A], f[r, F.B]):
            return True
    return False


# ----- scenario states -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_tick_equal_on_scenario_states(scenes: dict[str, Scene], name: str) -> None:
    scene = scenes[name]
    events = 0
    for n, (f, i) in enumerate(scene.states):
        tick = compare(f, i, scene.lanes, scene.width, scene.dt, f"{name} state {n}")
        rows = tick.events[:, E.ROW]
        assert np.all(np.diff(rows) > 0), "cut-in events are numbered in row order"
        events += tick.n_events
        # The tick did something: every kernel-driven row moved forward.
        driven = (i[:, I.ALIVE] == 1) & (i[:, I.EXTERNAL] == 0) & (f[:, F.SPEED] > 1.0)
        assert np.all(tick.moved[0][driven, F.X] > f[driven, F.X])
    if name == "cutin":
        assert events >= 5, "the cut-in scenario must exercise successful cut-ins"
    if name == "external_ego":
        f, i = scene.states[0]
        assert i[0, I.EXTERNAL] == 1 and i[0, I.HUMAN] == 0


def test_scenario_states_reach_the_branches(scenes: dict[str, Scene]) -> None:
    seen: set[str] = set()
    for scene in scenes.values():
        for f, i in scene.states:
            seen |= branches(f, i, run_tick(kernels, f, i, scene.lanes, scene.width, scene.dt))
            if "emergency braking" not in seen and emergency_braking(f, i, scene.lanes, scene.width):
                seen.add("emergency braking")
    wanted = {
        "abort",
        "cut-in",
        "cut-in refused",
        "cut-in committed",
        "cut-in ended",
        "cut-in move",
        "lane change",
        "decision due",
        "emergency braking",
        "tailgater",
        "heavy next to lane 0",
        "non-human row",
    }
    assert wanted <= seen, f"never reached: {sorted(wanted - seen)}"


def test_building_blocks_equal(scenes: dict[str, Scene]) -> None:
    """Neighbours, car following, safety, MOBIL and merge conflicts, for every row and lane."""
    scene = scenes["external_ego"]
    lanes, width = scene.lanes, scene.width
    for f, i in scene.states[:: len(scene.states) // 3]:
        members = kernels.lane_members(f, i, lanes, width)
        front, rear = reference.neighbour_tables(f, i, lanes, width)
        rows = np.flatnonzero(i[:, I.ALIVE])
        for k in range(lanes):
            want = np.array([kernels.neighbours(f, members, k, r) for r in rows])
            np.testing.assert_array_equal(front[k, rows], want[:, 0])
            np.testing.assert_array_equal(rear[k, rows], want[:, 1])
        assert np.count_nonzero(rear[:, rows] == 0) > 0, "the external ego follows someone"
        nb = (front, rear)
        asker = rows[i[rows, I.EXTERNAL] == 0]
        targets = i[:, I.TARGET].copy()
        lane = i[asker, I.LANE]
        for k in range(lanes):
            kk = np.full(asker.shape, k)
            lead = front[k, asker]
            back = rear[k, asker]
            np.testing.assert_allclose(
                reference._idm(f, asker, asker, lead),
                [kernels.idm(f, r, r, ld) for r, ld in zip(asker, lead)],
                RTOL,
                ATOL,
            )
            has = back >= 0
            np.testing.assert_allclose(
                reference._follower_acc(f, i, asker[has], back[has], asker[has]),
                [kernels.follower_acc(f, i, r, b, r) for r, b in zip(asker[has], back[has])],
                RTOL,
                ATOL,
            )
            braking = f[asker, F.SAFE_B]
            np.testing.assert_array_equal(
                reference._safe_in(f, i, nb, asker, kk, braking),
                [kernels.safe_in(f, i, members, r, k, b) for r, b in zip(asker, braking)],
            )
            np.testing.assert_allclose(
                reference._mobil_margin(f, i, nb, asker, kk),
                [kernels.mobil_margin(f, i, members, r, k) for r in asker],
                RTOL,
                ATOL,
            )
            for ahead_only in (False, True):
                np.testing.assert_array_equal(
                    reference._merge_conflict(f, nb, lanes, targets, asker, kk, lane, ahead_only),
                    [kernels.merge_conflict(f, i, members, lanes, targets, r, k, ahead_only) for r in asker],
                )


# ----- hand-made states ----------------------------------------------------------------------------------


@dataclass
class Sandbox:
    """A scenario state emptied around one human driver `r` (lane 1, 25 m/s); spare rows to place."""

    f: np.ndarray
    i: np.ndarray
    r: int
    spare: list[int]
    lanes: int
    width: float
    dt: float

    def place(self, row: int, lane: int, dx: float, speed: float, target: int | None = None) -> int:
        """Put `row` in `lane` as a car dx metres ahead of r, keeping its lane (or heading to `target`)."""
        f, i = self.f, self.i
        i[row, I.ALIVE], i[row, I.CRASHED], i[row, I.IMPACT], i[row, I.CUTTING] = 1, 0, 0, 0
        # A normal human driver (its own drawn parameters) in a car's body, so the gaps are known.
        i[row, I.KIND], i[row, I.HUMAN], i[row, I.HEAVY], i[row, I.EXTERNAL] = KIND_CODE["normal"], 1, 0, 0
        f[row, F.LENGTH], f[row, F.WIDTH], f[row, F.DIAG] = 5.0, 2.0, math.hypot(5.0, 2.0)
        i[row, I.LANE] = i[row, I.MOVE_LANE] = lane
        i[row, I.TARGET] = lane if target is None else target
        f[row, F.X], f[row, F.Y], f[row, F.HEADING] = f[self.r, F.X] + dx, lane * self.width, 0.0
        f[row, F.SPEED], f[row, F.ACC], f[row, F.STEER] = speed, 0.0, 0.0
        f[row, F.MOVE_START], f[row, F.TIMER], f[row, F.CUT_NEXT] = -math.inf, 0.0, math.inf
        f[row, F.IMPACT_X] = f[row, F.IMPACT_Y] = 0.0
        return row

    def use(self) -> int:
        """A spare row, placed by the caller."""
        return self.spare.pop(0)

    def changing_lane(self, target: int, elapsed: float = 0.5) -> None:
        """r is `elapsed` seconds into a lane change from lane 1 to `target`, still in lane 1."""
        f, i, r = self.f, self.i, self.r
        i[r, I.TARGET] = i[r, I.MOVE_LANE] = target
        f[r, F.MOVE_START], f[r, F.MOVE_DUR] = f[r, F.CLOCK] - elapsed, 5.0
        f[r, F.Y] += 0.5 * (target - 1)
        f[r, F.MOVE_FROM] = -self.width * (target - 1)

    def due(self) -> None:
        """r's next lane-change decision is due this tick."""
        self.f[self.r, F.TIMER] = self.f[self.r, F.LC_DELAY] + 0.01

    def tick(self, what: str) -> Tick:
        return compare(self.f, self.i, self.lanes, self.width, self.dt, what)


@pytest.fixture
def sandbox(scenes: dict[str, Scene]) -> Sandbox:
    scene = scenes["default"]
    f, i = (a.copy() for a in scene.states[-1])
    alive = np.flatnonzero(i[:, I.ALIVE])
    human = alive[
        (alive > 0)
        & (i[alive, I.KIND] == KIND_CODE["normal"])
        & (i[alive, I.HEAVY] == 0)
        & (i[alive, I.CRASHED] == 0)
    ]
    r = int(human[np.argmin(np.abs(f[human, F.X] - np.median(f[alive, F.X])))])
    spare = [int(s) for s in alive if s != r and s != 0]
    i[spare, I.ALIVE] = 0  # everyone but r and the ego leaves; the ego goes far ahead
    f[0, F.X] = f[r, F.X] + 900.0
    box = Sandbox(f, i, r, spare, scene.lanes, scene.width, scene.dt)
    box.place(r, 1, 0.0, 25.0)
    return box


def test_abort_when_the_target_lane_fills(sandbox: Sandbox) -> None:
    box, r = sandbox, sandbox.r
    box.changing_lane(2)
    kept = box.tick("lane change, target lane free")
    assert kept.decided[1][r, I.TARGET] == 2 and kept.decided[0][r, F.MOVE_DUR] == 5.0
    box.place(box.use(), 2, 2.0, 25.0)  # a car pulls alongside in the target lane
    aborted = box.tick("lane change, target lane taken")
    f, i = aborted.decided
    assert i[r, I.TARGET] == 1 and i[r, I.MOVE_LANE] == 1
    assert f[r, F.MOVE_START] == box.f[r, F.CLOCK]
    assert f[r, F.MOVE_DUR] == move_duration(ABORT_DURATION, f[r, F.MOVE_FROM], f[r, F.MOVE_RATE])
    assert f[r, F.MOVE_FROM] != 0.0  # the swerve back starts where the car is, not at the lane centre


def test_an_aborted_lane_change_turns_back_within_the_lateral_limit(sandbox: Sandbox) -> None:
    box, r = sandbox, sandbox.r
    box.f[r, F.LC_DUR] = 4.0  # a brisk change: the fastest sideways speed when it aborts
    box.changing_lane(2, elapsed=0.0)
    box.f[r, F.Y] = box.width  # at the lane centre, the move just started
    box.f[r, F.MOVE_FROM] = -box.width
    ys = []
    for tick in range(int(6.0 / box.dt)):
        if tick == int(2.0 / box.dt):  # halfway across, at full sideways speed: a car pulls alongside
            blocker = box.place(box.use(), 2, 1.0, float(box.f[r, F.SPEED]))
            box.f[blocker, F.MOVE_START] = -math.inf
        kernels.decide(box.f, box.i, box.lanes, box.width, np.zeros((box.f.shape[0], N_EVENT)))
        kernels.move(box.f, box.i, box.lanes, box.width, box.dt)
        ys.append(box.f[r, F.Y])
    y = np.array(ys)
    assert box.i[r, I.TARGET] == 1 and abs(y[-1] - box.width) < 0.3  # back in its lane
    assert np.ptp(y) > 1.0  # it had got well across before turning back
    lateral_acc = np.diff(y, 2) / box.dt**2
    assert np.abs(lateral_acc).max() <= 4.0


def test_abort_for_a_merge_from_two_lanes_over(sandbox: Sandbox) -> None:
    box, r = sandbox, sandbox.r
    box.changing_lane(2)
    other = box.place(box.use(), 3, -15.0, 25.0, target=2)  # behind: r goes first
    assert box.tick("merge conflict behind").decided[1][r, I.TARGET] == 2
    box.f[other, F.X] = box.f[r, F.X] + 15.0  # ahead: it goes first, r aborts
    assert box.tick("merge conflict ahead").decided[1][r, I.TARGET] == 1


@pytest.mark.parametrize(
    ("gap", "lead_speed", "least", "most"),
    [
        (211.0, 24.9, -2.0, math.inf),  # far behind a leader that will stop long before it is reached
        (3.0, 22.0, None, None),  # a genuinely close emergency: full braking (the class's most)
    ],
)
def test_emergency_layer_asks_whether_the_leader_stops_first(
    sandbox: Sandbox, gap: float, lead_speed: float, least: float | None, most: float | None
) -> None:
    box, r = sandbox, sandbox.r
    full = -box.f[r, F.BRAKE_MAX]
    least, most = (full, full) if least is None else (least, most)
    lead = box.place(box.use(), 1, gap + 5.0, lead_speed)  # two 5 m cars: bumper gap `gap`
    box.f[lead, F.ACC] = -8.0  # braking hard
    acc = box.tick(f"leader braking hard {gap} m ahead").decided[0][r, F.ACC]
    assert least <= acc <= most


def overtaking_setup(box: Sandbox) -> None:
    """r is due to decide behind a slow leader, with lane 0 blocked beside it: it wants lane 2."""
    box.due()
    box.place(box.use(), 1, 30.0, 10.0)
    box.place(box.use(), 0, 1.0, 25.0)


def test_mobil_changes_right_unless_a_merge_conflicts(sandbox: Sandbox) -> None:
    box, r = sandbox, sandbox.r
    overtaking_setup(box)
    free = box.tick("overtake, lane 2 free")
    assert free.decided[1][r, I.TARGET] == 2
    assert free.decided[0][r, F.TIMER] == 0.0
    assert free.decided[1][r, I.MOVE_LANE] == 2 and free.decided[0][r, F.MOVE_DUR] == box.f[r, F.LC_DUR]
    box.place(box.use(), 3, -10.0, 25.0, target=2)  # heading into lane 2 from lane 3: r keeps out
    assert box.tick("overtake, merge into lane 2 from lane 3").decided[1][r, I.TARGET] == 1


@pytest.mark.parametrize(("lead_speed", "target"), [(15.0, 1), (24.5, 2)])
def test_right_lookahead_veto(sandbox: Sandbox, lead_speed: float, target: int) -> None:
    box, r = sandbox, sandbox.r
    overtaking_setup(box)
    # A leader 60 m ahead in lane 2: 10 m/s slower is reached within the 15 s lookahead, 0.5 m/s not.
    box.place(box.use(), 2, 60.0, lead_speed)
    assert box.tick(f"lane-2 leader at {lead_speed} m/s").decided[1][r, I.TARGET] == target


@pytest.mark.parametrize(("heavy", "target"), [(0, 0), (1, 1)])
def test_heavy_vehicles_never_take_lane_0(sandbox: Sandbox, heavy: int, target: int) -> None:
    box, r = sandbox, sandbox.r
    box.due()
    box.i[r, I.HEAVY] = heavy
    box.place(box.use(), 1, 30.0, 10.0)
    box.place(box.use(), 2, 1.0, 25.0)  # lane 2 blocked beside it, lane 0 free
    assert box.tick(f"heavy={heavy}").decided[1][r, I.TARGET] == target


@pytest.mark.parametrize(("speed", "timer"), [(0.5, "due"), (25.0, "not due")])
def test_no_decision_when_slow_or_not_due(sandbox: Sandbox, speed: float, timer: str) -> None:
    box, r = sandbox, sandbox.r
    overtaking_setup(box)
    box.f[r, F.SPEED] = speed
    if timer == "not due":
        box.f[r, F.TIMER] = box.f[r, F.LC_DELAY] - 0.01
    f, i = box.tick(f"speed {speed}, decision {timer}").decided
    assert i[r, I.TARGET] == 1
    assert f[r, F.TIMER] == (0.0 if timer == "due" else box.f[r, F.TIMER])  # a due decision resets it


def test_follower_judged_with_the_askers_parameters_unless_human(sandbox: Sandbox) -> None:
    box, r = sandbox, sandbox.r
    rear = box.place(box.use(), 2, -15.0, 28.0)
    box.f[rear, F.T] = box.f[r, F.T] + 1.0  # its own time gap differs from the asker's
    nb = reference.neighbour_tables(box.f, box.i, box.lanes, box.width)
    assert nb[1][2, r] == rear
    values = {}
    for human in (0, 1):
        box.i[rear, I.HUMAN] = human
        got = kernels.follower_acc(box.f, box.i, r, rear, r)
        want = reference._follower_acc(box.f, box.i, np.array([r]), np.array([rear]), np.array([r]))[0]
        assert got == pytest.approx(want, rel=RTOL, abs=ATOL)
        driver = rear if human else r
        assert got == pytest.approx(kernels.idm(box.f, driver, rear, r), rel=RTOL, abs=ATOL)
        values[human] = got
    assert values[0] != pytest.approx(values[1])
    box.due()
    box.place(box.use(), 1, 30.0, 10.0)
    box.i[rear, I.HUMAN] = 0
    box.tick("a non-human follower in the lane r considers")


def make_cutter(box: Sandbox) -> int:
    """r becomes a cut-in rogue whose attempt is due, 25 m/s in lane 1."""
    f, i, r = box.f, box.i, box.r
    i[r, I.KIND] = K_CUTIN
    f[r, F.CUT_CLEAR], f[r, F.CUT_TGAP], f[r, F.CUT_DUR] = 2.0, 0.3, 2.5
    f[r, F.CUT_NEXT] = f[r, F.CLOCK] - 0.1
    return r


def test_cut_in_into_the_most_urgent_gap(sandbox: Sandbox) -> None:
    box = sandbox
    r = make_cutter(box)
    box.place(box.use(), 2, 15.0, 25.0)
    rear = box.place(box.use(), 2, -40.0, 27.0)  # closing at 2 m/s, brakes firmly at most: the urgent gap
    tick = box.tick("cut-in")
    f, i = tick.decided
    assert tick.n_events == 1
    e = tick.events[0]
    assert (e[E.ROW], e[E.FROM], e[E.TO], e[E.FOLLOWER]) == (r, 1, 2, rear)
    gap_rear = box.f[r, F.X] - box.f[rear, F.X] - (box.f[r, F.LENGTH] + box.f[rear, F.LENGTH]) / 2
    assert e[E.GAP_REAR] == pytest.approx(gap_rear)
    assert e[E.BRAKING] == pytest.approx(kernels.follower_acc(box.f, box.i, r, rear, r))
    assert i[r, I.TARGET] == 2 and i[r, I.CUTTING] == 1 and f[r, F.CUT_NEXT] == math.inf
    # The cut-in's own, short lateral move (longer only if it would swerve beyond LATERAL_ACC_MAX).
    assert f[r, F.MOVE_DUR] == move_duration(box.f[r, F.CUT_DUR], f[r, F.MOVE_FROM], f[r, F.MOVE_RATE])
    assert f[r, F.MOVE_DUR] < box.f[r, F.CUT_DUR] + 0.5


def test_no_cut_in_that_makes_the_follower_brake_harder_than_firmly(sandbox: Sandbox) -> None:
    box = sandbox
    r = make_cutter(box)
    box.place(box.use(), 2, 15.0, 25.0)
    rear = box.place(box.use(), 2, -16.0, 27.0)  # could stop, but only braking hard
    box.place(box.use(), 0, 3.0, 25.0)  # and lane 0 taken
    assert kernels.follower_acc(box.f, box.i, r, rear, r) < -CUTIN_FOLLOWER_BRAKING
    tick = box.tick("cut-in into a gap too short for firm braking")
    assert tick.n_events == 0 and tick.decided[1][r, I.TARGET] == 1


def test_cut_in_refused_looks_again_in_a_second(sandbox: Sandbox) -> None:
    box = sandbox
    r = make_cutter(box)
    box.place(box.use(), 2, -8.0, 27.0)  # too close behind in lane 2
    box.place(box.use(), 0, 3.0, 25.0)  # and lane 0 taken
    tick = box.tick("cut-in refused")
    assert tick.n_events == 0
    assert tick.decided[0][r, F.CUT_NEXT] == box.f[r, F.CLOCK] + 1.0
    box.f[r, F.SPEED] = 0.5  # too slow to try at all
    assert box.tick("cut-in, too slow").decided[0][r, F.CUT_NEXT] == box.f[r, F.CLOCK] + 1.0


def test_cut_in_committed_then_ended(sandbox: Sandbox) -> None:
    box = sandbox
    r = make_cutter(box)
    box.f[r, F.CUT_NEXT] = math.inf
    box.changing_lane(2)
    box.i[r, I.CUTTING] = 1
    box.place(box.use(), 2, 2.0, 25.0)  # a human driver would abort now
    f, i = box.tick("cut-in committed").decided
    assert i[r, I.TARGET] == 2 and i[r, I.CUTTING] == 1 and f[r, F.MOVE_DUR] == 5.0
    box.f[r, F.MOVE_START] = box.f[r, F.CLOCK] - 6.0  # the move is over
    f, i = box.tick("cut-in ended").decided
    assert i[r, I.CUTTING] == 0


def test_collisions_impacts_and_wrecks(sandbox: Sandbox) -> None:
    box = sandbox
    a, b, c = sorted(box.use() for _ in range(3))
    # Cars 5 m long: b overlaps a behind it and c ahead of it, and keeps the push of the later pair (b, c).
    box.place(a, 1, 200.0, 20.0)
    box.place(b, 1, 204.0, 20.0)
    box.f[b, F.Y] += 0.4
    box.place(c, 1, 208.2, 18.0)
    # d closes on e at 10 m/s: 0.7 m apart, 0.2 m after this tick's move, touching within the next dt.
    d, e = sorted(box.use() for _ in range(2))
    box.place(e, 2, 100.0, 10.0)
    box.place(d, 2, 94.3, 20.0)
    # Two wrecks on the very same spot (both brake alike, so they still are after the move): no centre
    # difference to orient the push, which then goes along minus the normal, and no new crash counted.
    g, h = sorted(box.use() for _ in range(2))
    for row in (g, h):
        box.place(row, 3, 300.0, 10.0)
    box.i[[g, h], I.CRASHED] = 1
    tick = box.tick("collisions")
    f, i = tick.collided
    assert tick.n_crashed == 3
    assert (f[g, F.IMPACT_X], f[g, F.IMPACT_Y], f[h, F.IMPACT_X], f[h, F.IMPACT_Y]) == (0.0, -1.0, 0.0, 1.0)
    assert all(i[[a, b, c], I.CRASHED]) and not any(i[[d, e], I.CRASHED])
    assert all(i[[a, b, c, d, e], I.IMPACT])
    p, q = np.array([b]), np.array([c])
    _, will, tx, ty = reference._polygons(f, p, q, box.dt)
    assert will[0] and (f[b, F.IMPACT_X], f[b, F.IMPACT_Y]) == (tx[0] / 2, ty[0] / 2)
    assert (f[c, F.IMPACT_X], f[c, F.IMPACT_Y]) == (-tx[0] / 2, -ty[0] / 2)
    assert f[d, F.IMPACT_X] < 0 < f[e, F.IMPACT_X]  # pushed apart along x
    # The next tick: pushes applied, every row involved is a wreck, wrecks do not decide and brake to a stop.
    nxt = compare(f, i, box.lanes, box.width, box.dt, "after the collisions")
    fd, idd = nxt.decided
    for row in (a, b, c):
        assert (fd[row, F.ACC], fd[row, F.STEER], idd[row, I.TARGET]) == (
            f[row, F.ACC],
            f[row, F.STEER],
            i[row, I.TARGET],
        )
    fm, im = nxt.moved
    assert all(im[[a, b, c, d, e], I.CRASHED]) and not any(im[[a, b, c, d, e], I.IMPACT])
    assert fm[b, F.Y] == pytest.approx(f[b, F.Y] + f[b, F.IMPACT_Y], abs=0.1)
    for row in (a, b, c):
        assert fm[row, F.ACC] == -f[row, F.SPEED] and fm[row, F.STEER] == 0.0
        assert fm[row, F.SPEED] == pytest.approx(f[row, F.SPEED] * (1 - box.dt))


def test_closest_lane_ties_go_to_the_first(sandbox: Sandbox) -> None:
    box = sandbox
    rows = [box.place(box.use(), 0, 50.0 * k, 20.0) for k in range(1, 4)]
    # On the line between lanes 0 and 1, on the one between 1 and 2, and just off it.
    box.f[rows, F.Y] = [0.5 * box.width, 1.5 * box.width, 1.5 * box.width + 1e-9]
    box.f[rows, F.STEER] = 0.0  # straight on, so y stays on the line
    want = [0, 1, 2]
    for engine in (kernels, reference):
        f, i = box.f.copy(), box.i.copy()
        engine.move(f, i, box.lanes, box.width, box.dt)
        np.testing.assert_array_equal(f[rows, F.Y], box.f[rows, F.Y])
        np.testing.assert_array_equal(i[rows, I.LANE], want)
    box.tick("on lane lines")


def test_ties_in_x(scenes: dict[str, Scene]) -> None:
    scene = scenes["default"]
    f, i = (a.copy() for a in scene.states[len(scene.states) // 2])
    f[:, F.X] = np.round(f[:, F.X] / 50.0) * 50.0  # many rows share an x, in a lane and across lanes
    alive = np.flatnonzero(i[:, I.ALIVE])
    assert alive.size - len(np.unique(f[alive, F.X])) > alive.size // 2, "rows level with another"
    same_lane = alive.size - len(np.unique(f[alive, F.X] + 1e5 * i[alive, I.LANE]))
    assert same_lane >= 5, "rows level with another in their own lane"
    tick = compare(f, i, scene.lanes, scene.width, scene.dt, "x on a 50 m grid")
    assert tick.n_crashed > 0  # level in one lane is on top of each other
    # The tie rules on a small table: r = 1 at x 0; rows 2 and 4 level with it, 3 and 5 ahead, 6 and 7
    # behind, all 2.5 m from lane 0's centre (in lanes 0 and 1 with the 1 m margin): as highway-env
    # breaks ties, the leader is the highest row level with or ahead of r, the follower the lowest of
    # the nearest behind.
    g, j = f[:8].copy(), i[:8].copy()
    j[:, I.ALIVE], j[:, I.EXTERNAL] = 1, 0
    g[:, F.Y] = scene.width / 2 + 0.5
    g[:, F.X] = [500.0, 0.0, 0.0, 10.0, 0.0, 10.0, -10.0, -10.0]
    members = kernels.lane_members(g, j, scene.lanes, scene.width)
    front, rear = reference.neighbour_tables(g, j, scene.lanes, scene.width)
    for lane, (r, want) in itertools.product(
        range(scene.lanes), [(1, (4, 6)), (3, (5, 1)), (6, (7, -1)), (7, (6, -1))]
    ):
        want = want if lane < 2 else (-1, -1)
        assert kernels.neighbours(g, members, lane, r) == want == (front[lane, r], rear[lane, r])


# ----- many ticks ----------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cutin", "tailgating_heavy"])
def test_engines_stay_together_for_100_ticks(scenes: dict[str, Scene], name: str) -> None:
    scene = scenes[name]
    state = {engine: [a.copy() for a in scene.states[0]] for engine in (kernels, reference)}
    start_lanes = scene.states[0][1][:, I.LANE].copy()
    n_events = 0
    for tick in range(100):
        counts = []
        for engine, (f, i) in state.items():
            events = np.zeros((f.shape[0], N_EVENT))
            n = engine.decide(f, i, scene.lanes, scene.width, events)
            # The road would draw the next wait from the rogue's stream; a fixed one keeps both alike.
            rows = events[:n, E.ROW].astype(int)
            f[rows, F.CUT_NEXT] = f[rows, F.CLOCK] + 2.0
            engine.move(f, i, scene.lanes, scene.width, scene.dt)
            counts.append((n, engine.collide(f, i, scene.dt)))
        assert counts[0] == counts[1], f"tick {tick}: (cut-ins, crashes)"
        n_events += counts[0][0]
        (fk, ik), (fr, ir) = state[kernels], state[reference]
        for col in (I.LANE, I.TARGET, I.MOVE_LANE, I.CRASHED, I.CUTTING, I.IMPACT):
            np.testing.assert_array_equal(ik[:, col], ir[:, col], err_msg=f"tick {tick} {I_NAMES[col]}")
        assert_tables((fk, ik), (fr, ir), f"{name} tick {tick}", rtol=1e-9, atol=1e-6)
    alive = ik[:, I.ALIVE] == 1
    assert np.any(ik[alive, I.LANE] != start_lanes[alive]), "nobody changed lanes in 100 ticks"
    if name == "cutin":
        assert n_events > 0
