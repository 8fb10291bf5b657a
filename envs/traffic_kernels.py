"""Compiled (numba) kernels of one traffic tick on `envs.traffic_arrays` tables: decide, move, collide.

The driving of every row (its parameters drawn by `envs.drivers`), the only implementation of it:
- `decide`: every row's lane-change decision (MOBIL with keep-right bias, cut-ins), steering
  (minimum-jerk lane changes, lane-keeping wander, zig-zag) and IIDM acceleration with the
  emergency layer. Every row decides on the state at the start of the tick (others' targets and
  accelerations as they were), so the result does not depend on the order of the rows.
- `move`: highway-env's kinematic bicycle step (`Vehicle.step`, action clipping, pending impacts).
- `collide`: highway-env's polygon test (`utils.are_polygons_intersecting`) on every pair that can
  touch, in row order (a vehicle in two collisions keeps the push of the later pair, as in
  `Road.step`).
Neighbours are those of highway-env's `Road.neighbour_vehicles`: a vehicle belongs to every lane whose
centre is within half a lane width + 1 m of it; the leader is the nearest member at or ahead of the
asker's x, the follower the nearest member strictly behind (ties as highway-env breaks them: the
leader is the last of equal x in road order, i.e. the highest row, the follower the first).
`tests/traffic_oracle.py` computes the same tick with NumPy arrays: the oracle the tests hold these to.
"""

from __future__ import annotations

import math

import numpy as np

from roguesim.predictor.kernel_cache import numba_cache_dir

numba_cache_dir()  # before the first @njit(cache=True): compiled kernels go to the user cache directory

from highway_env.vehicle.controller import ControlledVehicle  # noqa: E402
from numba import njit  # noqa: E402

from roguesim.envs import drivers  # noqa: E402
from roguesim.envs.collision_kernels import collide  # noqa: E402  (the tick's third stage)
from roguesim.envs.traffic_arrays import K_CUTIN, E, F, I  # noqa: E402

# highway-env's ControlledVehicle gains and limits (envs.drivers steers with the same law), and
# the drivers' constants: plain floats here, which numba compiles in as constants.
KP_LATERAL = float(ControlledVehicle.KP_LATERAL)  # [1/s]
KP_HEADING = float(ControlledVehicle.KP_HEADING)  # [1/s]
MAX_STEERING = float(ControlledVehicle.MAX_STEERING_ANGLE)  # [rad]
LANE_MARGIN = 1.0  # [m] Road.neighbour_vehicles counts a vehicle this far beyond a lane's edge in it
EMERGENCY_GAP = drivers.EMERGENCY_GAP  # [m]
ABORT_DURATION = drivers.ABORT_DURATION  # [s]
CUTIN_FOLLOWER_BRAKING = drivers.CUTIN_FOLLOWER_BRAKING  # [m/s2]


# ----- car following -----------------------------------------------------------------------------------


# The scalar formulas are envs.drivers' (the object engine's), compiled: one implementation of each.
iidm = njit(cache=True)(drivers.iidm)
min_jerk = njit(cache=True)(drivers.min_jerk)
emergency_deceleration = njit(cache=True)(drivers.emergency_deceleration)
rate_ramp = njit(cache=True)(drivers.rate_ramp)
cah = njit(cache=True)(drivers.cah)
acc_model = njit(cache=True)(drivers.acc_model)
move_duration = njit(cache=True)(drivers.move_duration)


@njit(cache=True)
def gap_ratio(f, p, v, v_front, gap):
    """s*/s with driver `p`'s parameters (a tailgater plans a late, kinematic approach)."""
    dv = v - v_front
    late = f[p, F.LATE_B]
    if late > 0.0:
        dynamic = v * f[p, F.T] + (dv * dv / (2.0 * late) if dv > 0.0 else 0.0)
    else:
        dynamic = v * f[p, F.T] + v * dv / (2.0 * math.sqrt(f[p, F.A] * f[p, F.B]))
    s_star = f[p, F.S0] + (dynamic if dynamic > 0.0 else 0.0)
    return s_star / (gap if gap > 0.1 else 0.1)


@njit(cache=True)
def idm(f, p, r, lead):
    """ACC-model acceleration (IIDM tempered by the constant-acceleration heuristic) of row `r`
    behind row `lead` (-1: free road) with driver `p`'s parameters, and the emergency layer."""
    v = max(f[r, F.SPEED], 0.0)
    v0 = max(f[r, F.V0], 0.0)
    v0 = v0 if v0 > 1e-2 else 1e-2
    a, b = f[p, F.A], f[p, F.B]
    if lead < 0:
        return iidm(v, v0, 0.0, a, b)
    gap = f[lead, F.X] - f[r, F.X] - (f[r, F.LENGTH] + f[lead, F.LENGTH]) / 2
    v_lead = max(f[lead, F.SPEED], 0.0)
    acc = iidm(v, v0, gap_ratio(f, p, v, f[lead, F.SPEED], gap), a, b)
    acc = acc_model(acc, cah(v, v_lead, f[lead, F.ACC], gap if gap > 0.1 else 0.1, a), b)
    if v > v_lead:
        # Emergency layer: at least the constant deceleration that keeps EMERGENCY_GAP behind a
        # leader that keeps braking as it does now until it stops (not forever).
        b_lead = -f[lead, F.ACC] if f[lead, F.ACC] < 0.0 else 0.0
        room = gap - EMERGENCY_GAP
        need = -emergency_deceleration(v, v_lead, b_lead, room if room > 0.1 else 0.1)
        if need < -b and need < acc:
            acc = need
    return acc


@njit(cache=True)
def follower_acc(f, i, asker, r, lead):
    """IDM of row `r` behind `lead`, judged with r's own parameters when r is a human driver (the
    asker's otherwise, as highway-env's IDMVehicle.acceleration does for a non-IDM ego)."""
    return idm(f, r if i[r, I.HUMAN] else asker, r, lead)


# ----- neighbours ----------------------------------------------------------------------------------------


@njit(cache=True)
def lane_members(f, i, lanes, width):
    """Per lane, the rows counted in it sorted by x (ties by row), how many there are, and their x."""
    n = f.shape[0]
    members = np.empty((lanes, n), np.int64)
    counts = np.zeros(lanes, np.int64)
    half = width / 2 + LANE_MARGIN
    for r in range(n):
        if i[r, I.ALIVE] == 0:
            continue
        y = f[r, F.Y]
        for k in range(lanes):
            if abs(y - k * width) <= half:
                members[k, counts[k]] = r
                counts[k] += 1
    keys = np.empty((lanes, n))  # the members' x, contiguous for the binary searches
    for k in range(lanes):
        c = counts[k]
        xs = np.empty(c)
        for j in range(c):
            xs[j] = f[members[k, j], F.X]
        order = np.argsort(xs, kind="mergesort")
        rows = members[k, :c].copy()
        for j in range(c):
            members[k, j] = rows[order[j]]
            keys[k, j] = xs[order[j]]
    return members, counts, keys


@njit(cache=True)
def neighbours(f, members, k, r):
    """(leader, follower) rows of row r in lane k (-1 where there is none); `members` is the
    (rows, counts, x) triple of lane_members."""
    return neighbours_at(members, k, f[r, F.X], r)


@njit(cache=True)
def neighbours_at(members, k, s, r):
    """(leader, follower) rows at x = s in lane k, row r left out (-1: none left out)."""
    rows, counts, keys = members
    c = counts[k]
    lo, hi = 0, c
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[k, mid] < s:
            lo = mid + 1
        else:
            hi = mid
    # highway-env's ties: the leader is the last of equal x in road (row) order, the follower the first.
    front = -1
    j = lo
    while j < c and rows[k, j] == r:
        j += 1
    if j < c:
        e = j
        while e + 1 < c and keys[k, e + 1] == keys[k, j]:
            e += 1
        while rows[k, e] == r:
            e -= 1
        front = rows[k, e]
    rear = -1
    if lo > 0:
        e = lo - 1
        while e > 0 and keys[k, e - 1] == keys[k, lo - 1]:
            e -= 1
        rear = rows[k, e]
    return front, rear


@njit(cache=True)
def bumper_gap(f, back, front):
    """Bumper-to-bumper distance from row `back` to row `front` along x [m]."""
    return f[front, F.X] - f[back, F.X] - (f[back, F.LENGTH] + f[front, F.LENGTH]) / 2


# ----- lane changes --------------------------------------------------------------------------------------


@njit(cache=True)
def safe_in(f, i, members, r, k, braking):
    """HumanDriver._safe_in: room in lane k; neither r nor its new follower brakes harder than `braking`."""
    front, rear = neighbours(f, members, k, r)
    if front >= 0:
        if bumper_gap(f, r, front) < f[r, F.S0]:
            return False
        if idm(f, r, r, front) < -braking:
            return False
    if rear >= 0:
        if bumper_gap(f, rear, r) < f[r, F.S0]:
            return False
        if follower_acc(f, i, r, rear, r) < -braking:
            return False
    return True


@njit(cache=True)
def mobil_margin(f, i, members, r, k):
    """HumanDriver.mobil_margin: MOBIL incentive minus the keep-right threshold (NaN: not allowed)."""
    if i[r, I.HEAVY] and k == 0:
        return np.nan
    if not safe_in(f, i, members, r, k, f[r, F.SAFE_B]):
        return np.nan
    new_front, new_rear = neighbours(f, members, k, r)
    old_front, old_rear = neighbours(f, members, i[r, I.LANE], r)
    gain = idm(f, r, r, new_front) - idm(f, r, r, old_front)
    p = f[r, F.POLITE]
    if new_rear >= 0:
        gain += p * (follower_acc(f, i, r, new_rear, r) - follower_acc(f, i, r, new_rear, new_front))
    if old_rear >= 0:
        gain += p * (follower_acc(f, i, r, old_rear, old_front) - follower_acc(f, i, r, old_rear, r))
    if k > i[r, I.LANE]:
        if new_front >= 0 and f[new_front, F.SPEED] < f[r, F.SPEED]:
            if bumper_gap(f, r, new_front) < f[r, F.RIGHT_LOOK] * (f[r, F.SPEED] - f[new_front, F.SPEED]):
                return np.nan  # would only have to pull out again
        return gain - f[r, F.ATH] + f[r, F.BIAS]
    return gain - f[r, F.ATH] - f[r, F.BIAS]


@njit(cache=True)
def merge_conflict(f, i, members, lanes, targets, r, k, ahead_only):
    """A vehicle two lanes over heading into lane k within 30 m or 2 s of r (ahead only: it goes first)."""
    far = 2 * k - i[r, I.LANE]
    if far < 0 or far >= lanes:
        return False
    reach = max(30.0, 2.0 * f[r, F.SPEED])
    front, rear = neighbours(f, members, far, r)
    for other in (front, rear):
        if other < 0 or targets[other] != k:
            continue
        d = f[other, F.X] - f[r, F.X]
        if abs(d) - (f[r, F.LENGTH] + f[other, F.LENGTH]) / 2 < reach and (d > 0 or not ahead_only):
            return True
    return False


@njit(cache=True)
def human_lane_policy(f, i, members, lanes, targets, r):
    """HumanDriver.change_lane_policy: the target lane after this tick's decision."""
    t = f[r, F.CLOCK]
    lane, target = i[r, I.LANE], targets[r]
    if t - f[r, F.MOVE_START] < f[r, F.MOVE_DUR]:
        if lane != target:
            still_safe = safe_in(f, i, members, r, target, f[r, F.BRAKE_MAX] / 2) and not (
                merge_conflict(f, i, members, lanes, targets, r, target, True)
            )
            if not still_safe:
                return lane  # abort
        return target
    if lane != target:
        return target
    if not f[r, F.LC_DELAY] < f[r, F.TIMER]:
        return target
    f[r, F.TIMER] = 0.0
    if f[r, F.SPEED] < 1.0:
        return target
    best, best_margin = -1, 0.0
    for k in (lane - 1, lane + 1):
        if k < 0 or k >= lanes or (i[r, I.HEAVY] and k == 0):
            continue
        if merge_conflict(f, i, members, lanes, targets, r, k, False):
            continue
        margin = mobil_margin(f, i, members, r, k)
        if margin > 0.0 and (best < 0 or margin > best_margin):
            best, best_margin = k, margin
    return best if best >= 0 else target


@njit(cache=True)
def cut_in(f, i, members, lanes, r, events, n_events):
    """CutInBehaviour._cut_in: the adjacent-lane gap MOBIL refuses whose follower would reach r soonest,
    or -1. Writes the event at events[n_events]."""
    lane = i[r, I.LANE]
    speed = f[r, F.SPEED]
    best, best_urgency = -1, np.inf
    best_front_gap = best_rear_gap = 0.0
    best_rear = -1
    for k in (lane - 1, lane + 1):
        if k < 0 or k >= lanes or (i[r, I.HEAVY] and k == 0):
            continue
        front, rear = neighbours(f, members, k, r)
        gap_front = bumper_gap(f, r, front) if front >= 0 else np.inf
        gap_rear = bumper_gap(f, rear, r) if rear >= 0 else np.inf
        v_rear = f[rear, F.SPEED] if rear >= 0 else 0.0
        if gap_front < max(f[r, F.CUT_CLEAR], f[r, F.CUT_TGAP] * speed):
            continue
        if gap_rear < max(f[r, F.CUT_CLEAR], f[r, F.CUT_TGAP] * v_rear):
            continue
        closing = v_rear - speed
        brake = f[rear, F.BRAKE_MAX] if rear >= 0 else 6.0
        room = gap_rear - 1.0
        if closing > 0 and (room <= 0.0 or closing * closing / (2 * room) > 0.7 * brake):
            continue  # the follower could not stop in time
        if rear >= 0 and follower_acc(f, i, r, rear, r) < -CUTIN_FOLLOWER_BRAKING:
            continue  # the follower would have to brake harder than firmly
        if mobil_margin(f, i, members, r, k) > 0.0:
            continue  # an ordinary lane change, not a cut-in
        if closing > 0:
            urgency = gap_rear / closing
        else:
            urgency = gap_rear / max(v_rear, 1.0) + 10.0
        if best < 0 or urgency < best_urgency:
            best, best_urgency = k, urgency
            best_front_gap, best_rear_gap, best_rear = gap_front, gap_rear, rear
    if best < 0:
        return -1
    e = events[n_events]
    e[E.ROW], e[E.FROM], e[E.TO] = r, lane, best
    e[E.GAP_FRONT], e[E.GAP_REAR], e[E.FOLLOWER] = best_front_gap, best_rear_gap, best_rear
    e[E.BRAKING] = follower_acc(f, i, r, best_rear, r) if best_rear >= 0 else 0.0
    return best


# ----- lateral control -----------------------------------------------------------------------------------


@njit(cache=True)
def lateral_reference(f, r):
    """Offset from the target lane's centre [m] row r steers to, and its rate [m/s]."""
    t = f[r, F.CLOCK]
    a1 = f[r, F.N1_W] * t + f[r, F.N1_PH]
    a2 = f[r, F.N2_W] * t + f[r, F.N2_PH]
    offset = f[r, F.N1_AMP] * math.sin(a1) + f[r, F.N2_AMP] * math.sin(a2)
    rate = f[r, F.N1_AMP] * f[r, F.N1_W] * math.cos(a1) + f[r, F.N2_AMP] * f[r, F.N2_W] * math.cos(a2)
    duration = f[r, F.MOVE_DUR]
    u = (t - f[r, F.MOVE_START]) / duration
    if u < 1.0:
        ramp, slope = min_jerk(u)
        glide, glide_slope = rate_ramp(u)
        offset += f[r, F.MOVE_FROM] * (1.0 - ramp) + f[r, F.MOVE_RATE] * duration * glide
        rate += -f[r, F.MOVE_FROM] * slope / duration + f[r, F.MOVE_RATE] * glide_slope
    return offset, rate


@njit(cache=True)
def clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True)
def steering(f, i, width, r, target):
    """HumanDriver.steering_control towards lane `target` (starts a new lateral move when it changed)."""
    lateral = f[r, F.Y] - target * width
    if target != i[r, I.MOVE_LANE]:
        aborted = f[r, F.CLOCK] - f[r, F.MOVE_START] < f[r, F.MOVE_DUR]
        if aborted:
            wanted = ABORT_DURATION
        else:
            wanted = f[r, F.CUT_DUR] if i[r, I.CUTTING] else f[r, F.LC_DUR]
        # The new path goes on from the point and rate of the one steered along so far (an abort
        # turns a sideways speed round, it does not stop it at once), relative to the new lane and
        # the wander the driver keeps on top: the steering command does not jump.
        path, path_rate = lateral_reference(f, r)
        shift = (i[r, I.MOVE_LANE] - target) * width
        i[r, I.MOVE_LANE] = target
        f[r, F.MOVE_START] = f[r, F.CLOCK]
        f[r, F.MOVE_FROM] = f[r, F.MOVE_RATE] = 0.0
        f[r, F.MOVE_DUR] = wanted
        wander, wander_rate = lateral_reference(f, r)
        f[r, F.MOVE_FROM] = shift + path - wander
        f[r, F.MOVE_RATE] = path_rate - wander_rate
        f[r, F.MOVE_DUR] = move_duration(wanted, f[r, F.MOVE_FROM], f[r, F.MOVE_RATE])
    offset, rate = lateral_reference(f, r)
    command = -KP_LATERAL * (lateral - offset) + rate
    v = f[r, F.SPEED]
    speed = v if abs(v) > 1e-2 else (1e-2 if v >= 0 else -1e-2)
    heading_command = math.asin(clip(command / speed, -1.0, 1.0))
    heading_ref = clip(heading_command, -math.pi / 4, math.pi / 4)
    error = (heading_ref - f[r, F.HEADING] + math.pi) % (2 * math.pi) - math.pi
    slip = math.asin(clip(f[r, F.LENGTH] / 2 / speed * (KP_HEADING * error), -1.0, 1.0))
    return clip(math.atan(2 * math.tan(slip)), -MAX_STEERING, MAX_STEERING)


# ----- start-up ------------------------------------------------------------------------------------------


@njit(cache=True)
def settle_start_speeds(f, i, lanes, width, least_acc):
    """Slow placed kernel-driven rows down, lane by lane from the front, until none would brake
    harder than `least_acc` (< 0) behind its leader at the first decision (closing speed included);
    returns how many rows were slowed."""
    members = lane_members(f, i, lanes, width)
    rows, counts, _ = members
    slowed = 0
    for k in range(lanes):
        for j in range(counts[k] - 2, -1, -1):  # the front row of the lane has no leader here
            r = rows[k, j]
            if i[r, I.EXTERNAL] or i[r, I.LANE] != k:
                continue
            lead = neighbours(f, members, k, r)[0]
            if lead < 0 or idm(f, r, r, lead) >= least_acc:
                continue
            lo, hi = 0.0, f[r, F.SPEED]  # bisection: the fastest speed that brakes no harder
            for _ in range(40):
                f[r, F.SPEED] = 0.5 * (lo + hi)
                if idm(f, r, r, lead) >= least_acc:
                    lo = f[r, F.SPEED]
                else:
                    hi = f[r, F.SPEED]
            f[r, F.SPEED] = lo
            slowed += 1
    return slowed


@njit(cache=True)
def settle_entry_speed(f, i, lanes, width, row, least_acc):
    """Speed a vehicle entering at `row` up (to its follower's speed and its own limiter at most)
    until that follower would brake no harder than `least_acc` for it at its next decision; True
    when it does not."""
    members = lane_members(f, i, lanes, width)
    rear = neighbours(f, members, i[row, I.LANE], row)[1]
    if rear < 0 or follower_acc(f, i, row, rear, row) >= least_acc:
        return True
    lo, hi = f[row, F.SPEED], max(f[row, F.SPEED], min(f[rear, F.SPEED], f[row, F.VMAX]))
    f[row, F.SPEED] = hi
    if follower_acc(f, i, row, rear, row) < least_acc:
        return False
    for _ in range(40):  # bisection: the slowest entry speed that leaves the follower comfortable
        f[row, F.SPEED] = 0.5 * (lo + hi)
        if follower_acc(f, i, row, rear, row) >= least_acc:
            hi = f[row, F.SPEED]
        else:
            lo = f[row, F.SPEED]
    f[row, F.SPEED] = hi
    return True


# ----- one tick ------------------------------------------------------------------------------------------


@njit(cache=True)
def decide(f, i, lanes, width, events):
    """Every kernel-driven row's target lane, steering and acceleration; returns the cut-in events
    written to `events` (a cut-in leaves F.CUT_NEXT at inf: the caller draws the next wait)."""
    n = f.shape[0]
    members = lane_members(f, i, lanes, width)
    targets = i[:, I.TARGET].copy()  # everyone decides on the targets as they were
    new_target = targets.copy()
    new_acc = f[:, F.ACC].copy()
    new_steer = f[:, F.STEER].copy()
    n_events = 0
    for r in range(n):
        if i[r, I.ALIVE] == 0 or i[r, I.EXTERNAL] or i[r, I.CRASHED]:
            continue
        target = -1
        if i[r, I.KIND] == K_CUTIN:
            t = f[r, F.CLOCK]
            moving = t - f[r, F.MOVE_START] < f[r, F.MOVE_DUR]
            if i[r, I.CUTTING]:
                if moving:
                    target = targets[r]  # committed: no abort
                else:
                    i[r, I.CUTTING] = 0
            if target < 0 and not moving and t >= f[r, F.CUT_NEXT]:
                k = cut_in(f, i, members, lanes, r, events, n_events) if f[r, F.SPEED] >= 1 else -1
                if k >= 0:
                    n_events += 1
                    i[r, I.CUTTING] = 1
                    f[r, F.CUT_NEXT] = np.inf
                    target = k
                else:
                    f[r, F.CUT_NEXT] = t + 1.0  # no gap now: look again in a second
        if target < 0:
            target = human_lane_policy(f, i, members, lanes, targets, r)
        new_target[r] = target
        new_steer[r] = steering(f, i, width, r, target)
        lane = i[r, I.LANE]
        acc = idm(f, r, r, neighbours(f, members, lane, r)[0])
        if lane != target:
            acc = min(acc, idm(f, r, r, neighbours(f, members, target, r)[0]))
        # A vehicle ahead in the next lane heading into this one is followed from the start of its
        # move (its signal and first sideways metres), not only once it is in the lane.
        for k in (lane - 1, lane + 1):
            if 0 <= k < lanes:
                front = neighbours(f, members, k, r)[0]
                if front >= 0 and targets[front] == lane:
                    acc = min(acc, idm(f, r, r, front))
        new_acc[r] = clip(acc, -f[r, F.BRAKE_MAX], f[r, F.ACC_MAX])
    i[:, I.TARGET] = new_target
    f[:, F.ACC] = new_acc
    f[:, F.STEER] = new_steer
    return n_events


@njit(cache=True)
def move(f, i, lanes, width, dt):
    """Vehicle.step for every kernel-driven row: clip the action, bicycle model, pending impact, lane."""
    for r in range(f.shape[0]):
        if i[r, I.ALIVE] == 0 or i[r, I.EXTERNAL]:
            continue
        v = f[r, F.SPEED]
        acc, steer = f[r, F.ACC], f[r, F.STEER]
        if i[r, I.CRASHED]:
            steer, acc = 0.0, -v
        if v > f[r, F.VMAX]:
            acc = min(acc, f[r, F.VMAX] - v)
        elif v < 0.0:
            acc = max(acc, -v)
        f[r, F.ACC], f[r, F.STEER] = acc, steer
        beta = math.atan(0.5 * math.tan(steer))
        h = f[r, F.HEADING]
        f[r, F.X] += v * math.cos(h + beta) * dt
        f[r, F.Y] += v * math.sin(h + beta) * dt
        if i[r, I.IMPACT]:
            f[r, F.X] += f[r, F.IMPACT_X]
            f[r, F.Y] += f[r, F.IMPACT_Y]
            f[r, F.IMPACT_X] = f[r, F.IMPACT_Y] = 0.0
            i[r, I.IMPACT] = 0
            i[r, I.CRASHED] = 1
        f[r, F.HEADING] = h + v * math.sin(beta) / (f[r, F.LENGTH] / 2) * dt
        f[r, F.SPEED] = v + acc * dt
        f[r, F.CLOCK] += dt
        f[r, F.TIMER] += dt
        y, best, best_d = f[r, F.Y], 0, np.inf
        for k in range(lanes):
            d = abs(y - k * width)
            if d < best_d:
                best, best_d = k, d
        i[r, I.LANE] = best


__all__ = [
    "collide",
    "decide",
    "lane_members",
    "move",
    "neighbours",
    "neighbours_at",
    "settle_entry_speed",
    "settle_start_speeds",
]
