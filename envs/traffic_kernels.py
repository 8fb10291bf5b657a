"""Compiled (numba) kernels of one traffic tick on `envs.traffic_arrays` tables: decide, move, collide.

The driving is `envs.drivers.HumanDriver` and the rogue behaviours of `envs.vehicles`, row by row:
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
`envs.traffic_reference` computes the same tick with NumPy arrays, for tests.
"""

from __future__ import annotations

import math

import numpy as np

from roguesim.predictor.kernel_cache import numba_cache_dir

numba_cache_dir()  # before the first @njit(cache=True): compiled kernels go to the user cache directory

from highway_env.vehicle.controller import ControlledVehicle  # noqa: E402
from numba import njit  # noqa: E402

from roguesim.envs import drivers  # noqa: E402
from roguesim.envs.traffic_arrays import (  # noqa: E402
    E_BRAKING,
    E_FOLLOWER,
    E_FROM,
    E_GAP_FRONT,
    E_GAP_REAR,
    E_ROW,
    E_TO,
    F_A,
    F_ACC,
    F_ACC_MAX,
    F_ATH,
    F_B,
    F_BIAS,
    F_BRAKE_MAX,
    F_CLOCK,
    F_CUT_CLEAR,
    F_CUT_DUR,
    F_CUT_NEXT,
    F_CUT_TGAP,
    F_DIAG,
    F_HEADING,
    F_IMPACT_X,
    F_IMPACT_Y,
    F_LATE_B,
    F_LC_DELAY,
    F_LC_DUR,
    F_LENGTH,
    F_MOVE_DUR,
    F_MOVE_FROM,
    F_MOVE_START,
    F_N1_AMP,
    F_N1_PH,
    F_N1_W,
    F_N2_AMP,
    F_N2_PH,
    F_N2_W,
    F_POLITE,
    F_RIGHT_LOOK,
    F_S0,
    F_SAFE_B,
    F_SPEED,
    F_STEER,
    F_T,
    F_TIMER,
    F_V0,
    F_VMAX,
    F_WIDTH,
    F_X,
    F_Y,
    I_ALIVE,
    I_CRASHED,
    I_CUTTING,
    I_EXTERNAL,
    I_HEAVY,
    I_HUMAN,
    I_IMPACT,
    I_KIND,
    I_LANE,
    I_MOVE_LANE,
    I_TARGET,
    K_CUTIN,
)

# highway-env's ControlledVehicle gains and limits (envs.drivers steers with the same law), and
# the drivers' constants: plain floats here, which numba compiles in as constants.
KP_LATERAL = float(ControlledVehicle.KP_LATERAL)  # [1/s]
KP_HEADING = float(ControlledVehicle.KP_HEADING)  # [1/s]
MAX_STEERING = float(ControlledVehicle.MAX_STEERING_ANGLE)  # [rad]
LANE_MARGIN = 1.0  # [m] Road.neighbour_vehicles counts a vehicle this far beyond a lane's edge in it
EMERGENCY_GAP = drivers.EMERGENCY_GAP  # [m]
ABORT_DURATION = drivers.ABORT_DURATION  # [s]
COLLISION_MARGIN = 1e-6  # [m] slack of the broad phase


# ----- car following -----------------------------------------------------------------------------------


# The scalar formulas are envs.drivers' (the object engine's), compiled: one implementation of each.
iidm = njit(cache=True)(drivers.iidm)
min_jerk = njit(cache=True)(drivers.min_jerk)


@njit(cache=True)
def gap_ratio(f, p, v, v_front, gap):
    """s*/s with driver `p`'s parameters (a tailgater plans a late, kinematic approach)."""
    dv = v - v_front
    late = f[p, F_LATE_B]
    if late > 0.0:
        dynamic = v * f[p, F_T] + (dv * dv / (2.0 * late) if dv > 0.0 else 0.0)
    else:
        dynamic = v * f[p, F_T] + v * dv / (2.0 * math.sqrt(f[p, F_A] * f[p, F_B]))
    s_star = f[p, F_S0] + (dynamic if dynamic > 0.0 else 0.0)
    return s_star / (gap if gap > 0.1 else 0.1)


@njit(cache=True)
def idm(f, p, r, lead):
    """IIDM acceleration of row `r` behind row `lead` (-1: free road) with driver `p`'s parameters."""
    v = max(f[r, F_SPEED], 0.0)
    v0 = max(f[r, F_V0], 0.0)
    v0 = v0 if v0 > 1e-2 else 1e-2
    a, b = f[p, F_A], f[p, F_B]
    if lead < 0:
        return iidm(v, v0, 0.0, a, b)
    gap = f[lead, F_X] - f[r, F_X] - (f[r, F_LENGTH] + f[lead, F_LENGTH]) / 2
    acc = iidm(v, v0, gap_ratio(f, p, v, f[lead, F_SPEED], gap), a, b)
    dv = v - f[lead, F_SPEED]
    if dv > 0.0:
        # Emergency layer: at least the constant deceleration that stops the closing before the gap
        # shrinks to EMERGENCY_GAP behind a leader that keeps braking as it does now.
        lead_acc = f[lead, F_ACC] if f[lead, F_ACC] < 0.0 else 0.0
        room = gap - EMERGENCY_GAP
        need = lead_acc - dv * dv / (2.0 * (room if room > 0.1 else 0.1))
        if need < -b and need < acc:
            acc = need
    return acc


@njit(cache=True)
def follower_acc(f, i, asker, r, lead):
    """IDM of row `r` behind `lead`, judged with r's own parameters when r is a human driver (the
    asker's otherwise, as highway-env's IDMVehicle.acceleration does for a non-IDM ego)."""
    return idm(f, r if i[r, I_HUMAN] else asker, r, lead)


# ----- neighbours ----------------------------------------------------------------------------------------


@njit(cache=True)
def lane_members(f, i, lanes, width):
    """Per lane, the rows counted in it sorted by x (ties by row), how many there are, and their x."""
    n = f.shape[0]
    members = np.empty((lanes, n), np.int64)
    counts = np.zeros(lanes, np.int64)
    half = width / 2 + LANE_MARGIN
    for r in range(n):
        if i[r, I_ALIVE] == 0:
            continue
        y = f[r, F_Y]
        for k in range(lanes):
            if abs(y - k * width) <= half:
                members[k, counts[k]] = r
                counts[k] += 1
    keys = np.empty((lanes, n))  # the members' x, contiguous for the binary searches
    for k in range(lanes):
        c = counts[k]
        xs = np.empty(c)
        for j in range(c):
            xs[j] = f[members[k, j], F_X]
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
    return neighbours_at(members, k, f[r, F_X], r)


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
    return f[front, F_X] - f[back, F_X] - (f[back, F_LENGTH] + f[front, F_LENGTH]) / 2


# ----- lane changes --------------------------------------------------------------------------------------


@njit(cache=True)
def safe_in(f, i, members, r, k, braking):
    """HumanDriver._safe_in: room in lane k; neither r nor its new follower brakes harder than `braking`."""
    front, rear = neighbours(f, members, k, r)
    if front >= 0:
        if bumper_gap(f, r, front) < f[r, F_S0]:
            return False
        if idm(f, r, r, front) < -braking:
            return False
    if rear >= 0:
        if bumper_gap(f, rear, r) < f[r, F_S0]:
            return False
        if follower_acc(f, i, r, rear, r) < -braking:
            return False
    return True


@njit(cache=True)
def mobil_margin(f, i, members, r, k):
    """HumanDriver.mobil_margin: MOBIL incentive minus the keep-right threshold (NaN: not allowed)."""
    if i[r, I_HEAVY] and k == 0:
        return np.nan
    if not safe_in(f, i, members, r, k, f[r, F_SAFE_B]):
        return np.nan
    new_front, new_rear = neighbours(f, members, k, r)
    old_front, old_rear = neighbours(f, members, i[r, I_LANE], r)
    gain = idm(f, r, r, new_front) - idm(f, r, r, old_front)
    p = f[r, F_POLITE]
    if new_rear >= 0:
        gain += p * (follower_acc(f, i, r, new_rear, r) - follower_acc(f, i, r, new_rear, new_front))
    if old_rear >= 0:
        gain += p * (follower_acc(f, i, r, old_rear, old_front) - follower_acc(f, i, r, old_rear, r))
    if k > i[r, I_LANE]:
        if new_front >= 0 and f[new_front, F_SPEED] < f[r, F_SPEED]:
            if bumper_gap(f, r, new_front) < f[r, F_RIGHT_LOOK] * (f[r, F_SPEED] - f[new_front, F_SPEED]):
                return np.nan  # would only have to pull out again
        return gain - f[r, F_ATH] + f[r, F_BIAS]
    return gain - f[r, F_ATH] - f[r, F_BIAS]


@njit(cache=True)
def merge_conflict(f, i, members, lanes, targets, r, k, ahead_only):
    """A vehicle two lanes over heading into lane k within 30 m or 2 s of r (ahead only: it goes first)."""
    far = 2 * k - i[r, I_LANE]
    if far < 0 or far >= lanes:
        return False
    reach = max(30.0, 2.0 * f[r, F_SPEED])
    front, rear = neighbours(f, members, far, r)
    for other in (front, rear):
        if other < 0 or targets[other] != k:
            continue
        d = f[other, F_X] - f[r, F_X]
        if abs(d) - (f[r, F_LENGTH] + f[other, F_LENGTH]) / 2 < reach and (d > 0 or not ahead_only):
            return True
    return False


@njit(cache=True)
def human_lane_policy(f, i, members, lanes, targets, r):
    """HumanDriver.change_lane_policy: the target lane after this tick's decision."""
    t = f[r, F_CLOCK]
    lane, target = i[r, I_LANE], targets[r]
    if t - f[r, F_MOVE_START] < f[r, F_MOVE_DUR]:
        if lane != target:
            still_safe = safe_in(f, i, members, r, target, f[r, F_BRAKE_MAX] / 2) and not (
                merge_conflict(f, i, members, lanes, targets, r, target, True)
            )
            if not still_safe:
                return lane  # abort
        return target
    if lane != target:
        return target
    if not f[r, F_LC_DELAY] < f[r, F_TIMER]:
        return target
    f[r, F_TIMER] = 0.0
    if f[r, F_SPEED] < 1.0:
        return target
    best, best_margin = -1, 0.0
    for k in (lane - 1, lane + 1):
        if k < 0 or k >= lanes or (i[r, I_HEAVY] and k == 0):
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
    lane = i[r, I_LANE]
    speed = f[r, F_SPEED]
    best, best_urgency = -1, np.inf
    best_front_gap = best_rear_gap = 0.0
    best_rear = -1
    for k in (lane - 1, lane + 1):
        if k < 0 or k >= lanes or (i[r, I_HEAVY] and k == 0):
            continue
        front, rear = neighbours(f, members, k, r)
        gap_front = bumper_gap(f, r, front) if front >= 0 else np.inf
        gap_rear = bumper_gap(f, rear, r) if rear >= 0 else np.inf
        v_rear = f[rear, F_SPEED] if rear >= 0 else 0.0
        if gap_front < max(f[r, F_CUT_CLEAR], f[r, F_CUT_TGAP] * speed):
            continue
        if gap_rear < max(f[r, F_CUT_CLEAR], f[r, F_CUT_TGAP] * v_rear):
            continue
        closing = v_rear - speed
        brake = f[rear, F_BRAKE_MAX] if rear >= 0 else 6.0
        room = gap_rear - 1.0
        if closing > 0 and (room <= 0.0 or closing * closing / (2 * room) > 0.7 * brake):
            continue  # the follower could not stop in time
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
    e[E_ROW], e[E_FROM], e[E_TO] = r, lane, best
    e[E_GAP_FRONT], e[E_GAP_REAR], e[E_FOLLOWER] = best_front_gap, best_rear_gap, best_rear
    e[E_BRAKING] = follower_acc(f, i, r, best_rear, r) if best_rear >= 0 else 0.0
    return best


# ----- lateral control -----------------------------------------------------------------------------------


@njit(cache=True)
def lateral_reference(f, r):
    """Offset from the target lane's centre [m] row r steers to, and its rate [m/s]."""
    t = f[r, F_CLOCK]
    a1 = f[r, F_N1_W] * t + f[r, F_N1_PH]
    a2 = f[r, F_N2_W] * t + f[r, F_N2_PH]
    offset = f[r, F_N1_AMP] * math.sin(a1) + f[r, F_N2_AMP] * math.sin(a2)
    rate = f[r, F_N1_AMP] * f[r, F_N1_W] * math.cos(a1) + f[r, F_N2_AMP] * f[r, F_N2_W] * math.cos(a2)
    u = (t - f[r, F_MOVE_START]) / f[r, F_MOVE_DUR]
    if u < 1.0:
        ramp, slope = min_jerk(u)
        offset += f[r, F_MOVE_FROM] * (1.0 - ramp)
        rate -= f[r, F_MOVE_FROM] * slope / f[r, F_MOVE_DUR]
    return offset, rate


@njit(cache=True)
def clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True)
def steering(f, i, width, r, target):
    """HumanDriver.steering_control towards lane `target` (starts a new lateral move when it changed)."""
    lateral = f[r, F_Y] - target * width
    if target != i[r, I_MOVE_LANE]:
        aborted = f[r, F_CLOCK] - f[r, F_MOVE_START] < f[r, F_MOVE_DUR]
        i[r, I_MOVE_LANE] = target
        f[r, F_MOVE_START] = f[r, F_CLOCK]
        if aborted:
            f[r, F_MOVE_DUR] = ABORT_DURATION
        else:
            f[r, F_MOVE_DUR] = f[r, F_CUT_DUR] if i[r, I_CUTTING] else f[r, F_LC_DUR]
        f[r, F_MOVE_FROM] = 0.0
        f[r, F_MOVE_FROM] = lateral - lateral_reference(f, r)[0]
    offset, rate = lateral_reference(f, r)
    command = -KP_LATERAL * (lateral - offset) + rate
    v = f[r, F_SPEED]
    speed = v if abs(v) > 1e-2 else (1e-2 if v >= 0 else -1e-2)
    heading_command = math.asin(clip(command / speed, -1.0, 1.0))
    heading_ref = clip(heading_command, -math.pi / 4, math.pi / 4)
    error = (heading_ref - f[r, F_HEADING] + math.pi) % (2 * math.pi) - math.pi
    slip = math.asin(clip(f[r, F_LENGTH] / 2 / speed * (KP_HEADING * error), -1.0, 1.0))
    return clip(math.atan(2 * math.tan(slip)), -MAX_STEERING, MAX_STEERING)


# ----- one tick ------------------------------------------------------------------------------------------


@njit(cache=True)
def decide(f, i, lanes, width, events):
    """Every kernel-driven row's target lane, steering and acceleration; returns the cut-in events
    written to `events` (a cut-in leaves F_CUT_NEXT at inf: the caller draws the next wait)."""
    n = f.shape[0]
    members = lane_members(f, i, lanes, width)
    targets = i[:, I_TARGET].copy()  # everyone decides on the targets as they were
    new_target = targets.copy()
    new_acc = f[:, F_ACC].copy()
    new_steer = f[:, F_STEER].copy()
    n_events = 0
    for r in range(n):
        if i[r, I_ALIVE] == 0 or i[r, I_EXTERNAL] or i[r, I_CRASHED]:
            continue
        target = -1
        if i[r, I_KIND] == K_CUTIN:
            t = f[r, F_CLOCK]
            moving = t - f[r, F_MOVE_START] < f[r, F_MOVE_DUR]
            if i[r, I_CUTTING]:
                if moving:
                    target = targets[r]  # committed: no abort
                else:
                    i[r, I_CUTTING] = 0
            if target < 0 and not moving and t >= f[r, F_CUT_NEXT]:
                k = cut_in(f, i, members, lanes, r, events, n_events) if f[r, F_SPEED] >= 1 else -1
                if k >= 0:
                    n_events += 1
                    i[r, I_CUTTING] = 1
                    f[r, F_CUT_NEXT] = np.inf
                    target = k
                else:
                    f[r, F_CUT_NEXT] = t + 1.0  # no gap now: look again in a second
        if target < 0:
            target = human_lane_policy(f, i, members, lanes, targets, r)
        new_target[r] = target
        new_steer[r] = steering(f, i, width, r, target)
        lane = i[r, I_LANE]
        acc = idm(f, r, r, neighbours(f, members, lane, r)[0])
        if lane != target:
            acc = min(acc, idm(f, r, r, neighbours(f, members, target, r)[0]))
        new_acc[r] = clip(acc, -f[r, F_BRAKE_MAX], f[r, F_ACC_MAX])
    i[:, I_TARGET] = new_target
    f[:, F_ACC] = new_acc
    f[:, F_STEER] = new_steer
    return n_events


@njit(cache=True)
def move(f, i, lanes, width, dt):
    """Vehicle.step for every kernel-driven row: clip the action, bicycle model, pending impact, lane."""
    for r in range(f.shape[0]):
        if i[r, I_ALIVE] == 0 or i[r, I_EXTERNAL]:
            continue
        v = f[r, F_SPEED]
        acc, steer = f[r, F_ACC], f[r, F_STEER]
        if i[r, I_CRASHED]:
            steer, acc = 0.0, -v
        if v > f[r, F_VMAX]:
            acc = min(acc, f[r, F_VMAX] - v)
        elif v < 0.0:
            acc = max(acc, -v)
        f[r, F_ACC], f[r, F_STEER] = acc, steer
        beta = math.atan(0.5 * math.tan(steer))
        h = f[r, F_HEADING]
        f[r, F_X] += v * math.cos(h + beta) * dt
        f[r, F_Y] += v * math.sin(h + beta) * dt
        if i[r, I_IMPACT]:
            f[r, F_X] += f[r, F_IMPACT_X]
            f[r, F_Y] += f[r, F_IMPACT_Y]
            f[r, F_IMPACT_X] = f[r, F_IMPACT_Y] = 0.0
            i[r, I_IMPACT] = 0
            i[r, I_CRASHED] = 1
        f[r, F_HEADING] = h + v * math.sin(beta) / (f[r, F_LENGTH] / 2) * dt
        f[r, F_SPEED] = v + acc * dt
        f[r, F_CLOCK] += dt
        f[r, F_TIMER] += dt
        y, best, best_d = f[r, F_Y], 0, np.inf
        for k in range(lanes):
            d = abs(y - k * width)
            if d < best_d:
                best, best_d = k, d
        i[r, I_LANE] = best


@njit(cache=True)
def _corners(x, y, h, length, width):
    """The body's corners in highway-env's polygon order (rear right, rear left, front left, front right)."""
    c, s = math.cos(h), math.sin(h)
    out = np.empty((4, 2))
    signs = ((-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0))
    for k in range(4):
        lx, ly = signs[k][0] * length / 2, signs[k][1] * width / 2
        out[k, 0] = c * lx - s * ly + x
        out[k, 1] = s * lx + c * ly + y
    return out


@njit(cache=True)
def polygons_intersecting(pa, pb, dax, day, dbx, dby, ca, cb):
    """highway-env's are_polygons_intersecting on two 4-corner bodies with displacements over dt:
    (intersecting, will intersect, translation x, translation y); ca, cb are the body centres."""
    intersecting = will = True
    min_distance = np.inf
    tx = ty = 0.0
    for poly in (pa, pb):
        for e in range(4):
            p1, p2 = poly[e], poly[(e + 1) % 4]
            nx, ny = -p2[1] + p1[1], p2[0] - p1[0]
            norm = math.sqrt(nx * nx + ny * ny)
            nx, ny = nx / norm, ny / norm
            min_a = max_a = pa[0, 0] * nx + pa[0, 1] * ny
            min_b = max_b = pb[0, 0] * nx + pb[0, 1] * ny
            for q in range(1, 4):
                va = pa[q, 0] * nx + pa[q, 1] * ny
                vb = pb[q, 0] * nx + pb[q, 1] * ny
                min_a, max_a = min(min_a, va), max(max_a, va)
                min_b, max_b = min(min_b, vb), max(max_b, vb)
            if (min_b - max_a if min_a < min_b else min_a - max_b) > 0:
                intersecting = False
            projection = nx * (dax - dbx) + ny * (day - dby)
            if projection < 0:
                min_a += projection
            else:
                max_a += projection
            distance = min_b - max_a if min_a < min_b else min_a - max_b
            if distance > 0:
                will = False
            if not intersecting and not will:
                return False, False, 0.0, 0.0
            if abs(distance) < min_distance:
                min_distance = abs(distance)
                sign = 1.0 if (ca[0] - cb[0]) * nx + (ca[1] - cb[1]) * ny > 0 else -1.0
                tx, ty = sign * nx, sign * ny
    if will:
        return intersecting, will, min_distance * tx, min_distance * ty
    return intersecting, will, 0.0, 0.0


@njit(cache=True)
def collide(f, i, dt):
    """Road.step's collision pass over every pair that can touch; returns how many rows crashed."""
    rows = np.flatnonzero(i[:, I_ALIVE])
    n = rows.size
    if n < 2:
        return 0
    xs = f[rows, F_X]
    order = rows[np.argsort(xs, kind="mergesort")]
    reach = COLLISION_MARGIN
    diag_max = speed_max = 0.0
    for r in rows:
        diag_max = max(diag_max, f[r, F_DIAG])
        speed_max = max(speed_max, abs(f[r, F_SPEED]))
    reach += diag_max + speed_max * dt
    pairs = np.empty((4 * n, 2), np.int64)
    found = 0
    for a in range(n):
        ra = order[a]
        for b in range(a + 1, n):
            rb = order[b]
            if f[rb, F_X] - f[ra, F_X] > reach:
                break
            p, q = min(ra, rb), max(ra, rb)
            dx, dy = f[q, F_X] - f[p, F_X], f[q, F_Y] - f[p, F_Y]
            if abs(dy) > reach:
                continue
            if math.sqrt(dx * dx + dy * dy) > (f[p, F_DIAG] + f[q, F_DIAG]) / 2 + f[p, F_SPEED] * dt:
                continue
            if found == pairs.shape[0]:
                pairs = np.concatenate((pairs, np.empty_like(pairs)))
            pairs[found, 0], pairs[found, 1] = p, q
            found += 1
    if found == 0:
        return 0
    pairs = pairs[:found]
    keys = pairs[:, 0] * f.shape[0] + pairs[:, 1]
    crashed = 0
    for k in np.argsort(keys):
        p, q = pairs[k, 0], pairs[k, 1]
        pa = _corners(f[p, F_X], f[p, F_Y], f[p, F_HEADING], f[p, F_LENGTH], f[p, F_WIDTH])
        pb = _corners(f[q, F_X], f[q, F_Y], f[q, F_HEADING], f[q, F_LENGTH], f[q, F_WIDTH])
        vp, hp, vq, hq = f[p, F_SPEED], f[p, F_HEADING], f[q, F_SPEED], f[q, F_HEADING]
        hit, will, tx, ty = polygons_intersecting(
            pa,
            pb,
            vp * math.cos(hp) * dt,
            vp * math.sin(hp) * dt,
            vq * math.cos(hq) * dt,
            vq * math.sin(hq) * dt,
            (f[p, F_X], f[p, F_Y]),
            (f[q, F_X], f[q, F_Y]),
        )
        if will:
            f[p, F_IMPACT_X], f[p, F_IMPACT_Y] = tx / 2, ty / 2
            f[q, F_IMPACT_X], f[q, F_IMPACT_Y] = -tx / 2, -ty / 2
            i[p, I_IMPACT] = i[q, I_IMPACT] = 1
        if hit:
            crashed += (1 - i[p, I_CRASHED]) + (1 - i[q, I_CRASHED])
            i[p, I_CRASHED] = i[q, I_CRASHED] = 1
    return crashed
