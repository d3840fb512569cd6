"""What a bridge's tlog says about its setpoints and the flight: the commanded tilt, how much
the attitude command changes from one setpoint to the next (chatter), and the vehicle's
speed and distance to a goal, from the state messages the autopilot sent.

    python3 tools/fptlog.py bridge.tlog [--goal N,E,D] [--from S] [--to S]

Used by tools/test_real_autopilot.py for the numbers it reports."""

import argparse
import math
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def quantile(xs, q):
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))]


def quat_angle_deg(a, b):
    """Angle of the rotation between unit quaternions a and b (w, x, y, z)."""
    d = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2 * math.acos(min(1.0, d)))


def tilt_deg(q):
    """Tilt of body z from vertical for an NED/FRD attitude quaternion (w, x, y, z)."""
    w, x, y, z = q
    # R[2][2] of the rotation matrix: cos(tilt).
    c = 1 - 2 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def read(path, autopilot=(None, 1), bridge_comp=None):
    """The bridge's SET_ATTITUDE_TARGETs and the autopilot's states, with tlog times (s)."""
    log = mavutil.mavlink_connection(path, robust_parsing=True)
    setpoints, states = [], []
    while True:
        m = log.recv_match()
        if m is None:
            break
        t = getattr(m, "_timestamp", 0.0)
        kind = m.get_type()
        if kind == "SET_ATTITUDE_TARGET" and (bridge_comp is None or m.get_srcComponent() == bridge_comp):
            setpoints.append((t, m.time_boot_ms, tuple(m.q), m.thrust))
        elif kind == "LOCAL_POSITION_NED" and m.get_srcComponent() == 1:
            states.append((t, m.time_boot_ms, (m.x, m.y, m.z), (m.vx, m.vy, m.vz)))
        elif kind == "ODOMETRY" and m.get_srcComponent() == 1:
            states.append((t, m.time_usec // 1000, (m.x, m.y, m.z), (m.vx, m.vy, m.vz)))
    return setpoints, states


def report(path, goal=None, t_from=None, t_to=None):
    setpoints, states = read(path)
    t0 = setpoints[0][0] if setpoints else (states[0][0] if states else 0.0)
    lo = t0 + (t_from or 0.0)
    hi = t0 + t_to if t_to is not None else float("inf")
    sp = [s for s in setpoints if lo <= s[0] <= hi]
    st = [s for s in states if lo <= s[0] <= hi]
    steps = [quat_angle_deg(a[2], b[2]) for a, b in zip(sp, sp[1:])]
    tilts = [tilt_deg(s[2]) for s in sp]
    r = {
        "setpoints": len(sp),
        "tilt_max_deg": max(tilts, default=float("nan")),
        "tilt_p95_deg": quantile(tilts, 0.95),
        "step_median_deg": quantile(steps, 0.5),
        "step_p95_deg": quantile(steps, 0.95),
        "step_max_deg": max(steps, default=float("nan")),
        "steps_over_5deg": sum(1 for x in steps if x > 5.0),
        "speed_max_mps": max((math.hypot(v[0], v[1]) for _, _, _, v in st), default=float("nan")),
    }
    if goal is not None and st:
        eh = [math.hypot(p[0] - goal[0], p[1] - goal[1]) for _, _, p, _ in st]
        ez = [abs(p[2] - goal[2]) for _, _, p, _ in st]
        r.update(horizontal_error_max_m=max(eh), horizontal_error_mean_m=sum(eh) / len(eh), vertical_error_max_m=max(ez))
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tlog")
    ap.add_argument("--goal", help="N,E,D (m) of the autopilot's local frame: errors to it")
    ap.add_argument("--from", dest="t_from", type=float, help="seconds after the first setpoint")
    ap.add_argument("--to", dest="t_to", type=float)
    a = ap.parse_args()
    goal = tuple(float(x) for x in a.goal.split(",")) if a.goal else None
    for k, v in report(a.tlog, goal, a.t_from, a.t_to).items():
        print(f"{k:26} {v:.3f}" if isinstance(v, float) else f"{k:26} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
