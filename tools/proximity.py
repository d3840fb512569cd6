#!/usr/bin/env python3
"""A proximity sensor companion for autopilots that have none (ArduCopter SITL, PX4 SIH):
virtual vertical cylinders and boxes (walls), sensed from the vehicle's own state.

It reads LOCAL_POSITION_NED and ATTITUDE_QUATERNION from the autopilot on a link of its own
(asked for at 50 Hz with SET_MESSAGE_INTERVAL, `--rate`), and publishes, as a component of the
vehicle's system (158, MAV_COMP_ID_PERIPHERAL by default), what a real companion would:

- OBSTACLE_DISTANCE_3D, one per cylinder within range, the closest point of its surface in
  MAV_FRAME_BODY_FRD, stamped with the state's time_boot_ms (so the bridge places it with the
  state it was measured from);
- OBSTACLE_DISTANCE, a 72-sector horizontal scan (5 degrees, body frame, cm; max_distance + 1
  = nothing in that sector, as the MAVLink spec says), at 10 Hz: it keeps proximity fresh when
  nothing is in range, and ArduPilot's proximity library (PRX1_TYPE = 2) reads it too.

Over UDP (ArduCopter started with `--serial2 udpclient:127.0.0.1:14560`, the bridge on
`udpin:0.0.0.0:14540`), publishing straight to the bridge:

    python3 tools/proximity.py --autopilot udpin:127.0.0.1:14560 \\
        --to udpout:127.0.0.1:14540 --cylinder 2.0,0.05,0.15

Over TCP (ArduCopter SITL's default serial ports: SERIAL0 tcp:5760, SERIAL1 5762, SERIAL2
5763, plus 10 per `-I` instance), publishing on the autopilot's own link (`--to same`): ArduPilot
forwards a message without a target system to every other link it has heard from
(`libraries/GCS_MAVLink/MAVLink_routing.cpp`, rule 2a), so the bridge on SERIAL0 receives it as
component 158 of system 1. A SITL serial port takes one TCP client: the sensor needs a port of
its own.

    arducopter --model x --defaults fp.parm -w ...          # SERIAL0..2 listen on 5760, 5762, 5763
    fieldpilot bridge --autopilot tcpout:127.0.0.1:5760 --proximity-compid 158 --goto 4,0,-2.5
    python3 tools/proximity.py --autopilot tcp:127.0.0.1:5762 --to same --cylinder 2.0,0.05,0.15

PX4 SITL has no TCP MAVLink link: use its UDP ports (the payload link 14280 -> 14030 for this
tool's state, the onboard link 14580 -> 14540 for the bridge).

`--cylinder N,E,RADIUS` and `--box N0,E0,N1,E1` (metres, the autopilot's local NED frame; a
box is a vertical prism over the rectangle with those corners: a wall, a building) may be
repeated. A wall across the way with a door is two boxes with the door's width between them.
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
from pymavlink import mavutil  # noqa: E402

SECTORS = 72
INCREMENT_DEG = 5.0
MAV_FRAME_BODY_FRD = 12
MAV_DISTANCE_SENSOR_LASER = 0


def rotate_ned_to_body(q, v):
    """v (NED) in the body FRD frame of attitude q = (w, x, y, z), body -> NED."""
    w, x, y, z = q
    # R^T v, with R the rotation of q.
    r = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return [sum(r[i][k] * v[i] for i in range(3)) for k in range(3)]


def yaw_of(q):
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def closest_points(p, obstacles, range_m):
    """(obstacle id, NED vector from p to the closest surface point) per obstacle in range
    (none for an obstacle p is inside): cylinders (n, e, r) and boxes (n0, e0, n1, e1)."""
    out = []
    for i, o in enumerate(obstacles):
        v = closest_of(p, o)
        if v is not None and math.hypot(v[0], v[1]) <= range_m:
            out.append((i, v))
    return out


def closest_of(p, o):
    """NED vector from p to the closest point of obstacle o's surface, or None inside it."""
    if len(o) == 3:
        n, e, r = o
        dn, de = p[0] - n, p[1] - e
        h = math.hypot(dn, de)
        if h <= r:
            return None
        k = r / h
        return [n + dn * k - p[0], e + de * k - p[1], 0.0]
    n0, e0, n1, e1 = o
    cn, ce = min(max(p[0], n0), n1), min(max(p[1], e0), e1)
    if (cn, ce) == (p[0], p[1]):
        return None
    return [cn - p[0], ce - p[1], 0.0]


def ray_distance(p, heading, obstacles):
    """Distance (m) along a horizontal ray from p at `heading` (rad from north) to the
    nearest obstacle's surface, or None."""
    c, s = math.cos(heading), math.sin(heading)
    best = None
    for o in obstacles:
        t = ray_to_cylinder(p, c, s, o) if len(o) == 3 else ray_to_box(p, c, s, o)
        if t is not None and (best is None or t < best):
            best = t
    return best


def ray_to_cylinder(p, c, s, o):
    n, e, r = o
    fn, fe = p[0] - n, p[1] - e
    b = fn * c + fe * s
    disc = b * b - (fn * fn + fe * fe - r * r)
    if disc < 0:
        return None
    t = -b - math.sqrt(disc)
    return t if t >= 0 else None


def ray_to_box(p, c, s, o):
    """The slab test: where the ray enters the rectangle (None if it misses or starts inside)."""
    n0, e0, n1, e1 = o
    t_in, t_out = -math.inf, math.inf
    for x, d, lo, hi in ((p[0], c, n0, n1), (p[1], s, e0, e1)):
        if abs(d) < 1e-12:
            if not lo <= x <= hi:
                return None
            continue
        a, b = (lo - x) / d, (hi - x) / d
        t_in, t_out = max(t_in, min(a, b)), min(t_out, max(a, b))
    if t_in > t_out or t_in < 0:
        return None
    return t_in


def scan(p, yaw, obstacles, min_cm, max_cm):
    """72 sector distances (cm), sector 0 straight ahead, clockwise."""
    out = []
    for i in range(SECTORS):
        d = ray_distance(p, yaw + math.radians(i * INCREMENT_DEG), obstacles)
        if d is None or d * 100 > max_cm:
            out.append(max_cm + 1)
        else:
            out.append(max(min_cm, int(round(d * 100))))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--autopilot", required=True, help="pymavlink URL of the autopilot link to read the state from")
    ap.add_argument("--to", required=True,
                    help="pymavlink URL to publish to (the bridge's link), or `same`: on the autopilot link, "
                         "which ArduPilot routes to its other links")
    ap.add_argument("--sysid", type=int, default=1, help="the vehicle's system id (the autopilot's)")
    ap.add_argument("--compid", type=int, default=158, help="this sensor's component id")
    ap.add_argument("--cylinder", action="append", default=[], help="N,E,RADIUS in metres (local NED); repeatable")
    ap.add_argument("--box", action="append", default=[],
                    help="N0,E0,N1,E1: a vertical prism over the rectangle with these corners (m, local NED); repeatable")
    ap.add_argument("--range", type=float, default=2.0, help="sensing range (m); the paper's 2")
    ap.add_argument("--rate", type=float, default=50.0,
                    help="state rate asked of the autopilot (Hz); PX4 SITL's payload link carries 4000 B/s: 20")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0 = never)")
    args = ap.parse_args(argv)
    obstacles = []  # cylinders, then boxes; an index is the OBSTACLE_DISTANCE_3D id
    for c in args.cylinder:
        try:
            n, e, r = (float(x) for x in c.split(","))
        except ValueError:
            ap.error(f"--cylinder {c!r}: expected N,E,RADIUS")
        if not (r > 0 and all(math.isfinite(v) for v in (n, e, r))):
            ap.error(f"--cylinder {c!r}: a finite position and a positive radius")
        obstacles.append((n, e, r))
    for b in args.box:
        try:
            n0, e0, n1, e1 = (float(x) for x in b.split(","))
        except ValueError:
            ap.error(f"--box {b!r}: expected N0,E0,N1,E1")
        if not (all(math.isfinite(v) for v in (n0, e0, n1, e1)) and n0 != n1 and e0 != e1):
            ap.error(f"--box {b!r}: finite corners of a rectangle with an area")
        obstacles.append((min(n0, n1), min(e0, e1), max(n0, n1), max(e0, e1)))
    if args.to == "same":
        # One link both ways, everything sent as the sensor component of the vehicle's system.
        src = mavutil.mavlink_connection(args.autopilot, source_system=args.sysid, source_component=args.compid)
        dst = src
    else:
        src = mavutil.mavlink_connection(args.autopilot, source_system=255, source_component=args.compid)
        dst = mavutil.mavlink_connection(args.to, source_system=args.sysid, source_component=args.compid)
    start = time.time()
    asked = 0.0
    q = None
    last_scan = 0.0
    sent = 0
    while args.duration <= 0 or time.time() - start < args.duration:
        now = time.time()
        if now - asked > 2.0 and src.target_system:
            asked = now
            for msg_id in (31, 32):  # ATTITUDE_QUATERNION, LOCAL_POSITION_NED at --rate
                src.mav.command_long_send(src.target_system, 1, 511, 0, msg_id, 1e6 / args.rate, 0, 0, 0, 0, 0)
            # What this link streams unasked and this sensor does not read, off (interval -1):
            # PX4 SITL's payload link (14280 -> 14030, 4000 B/s, onboard mode) is full of
            # ODOMETRY, HIGHRES_IMU, ATTITUDE, GPS_RAW_INT and GLOBAL_POSITION_INT, and carried
            # LOCAL_POSITION_NED at 3-4 Hz: the sensor's readings came 0.3-0.55 s apart and the
            # bridge held on stale proximity (issue #31). Only this link's streams change.
            for msg_id in (331, 105, 30, 24, 33):
                src.mav.command_long_send(src.target_system, 1, 511, 0, msg_id, -1, 0, 0, 0, 0, 0)
        m = src.recv_match(type=["HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"], blocking=True, timeout=0.5)
        if m is None:
            continue
        if m.get_srcSystem() != args.sysid or m.get_srcComponent() != 1:
            continue
        t = m.get_type()
        if t == "HEARTBEAT":
            if not src.target_system:
                src.target_system = args.sysid
            continue
        if t == "ATTITUDE_QUATERNION":
            q = (m.q1, m.q2, m.q3, m.q4)
            continue
        if q is None:
            continue
        p = (m.x, m.y, m.z)
        for oid, v_ned in closest_points(p, obstacles, args.range):
            b = rotate_ned_to_body(q, v_ned)
            dst.mav.obstacle_distance_3d_send(m.time_boot_ms, MAV_DISTANCE_SENSOR_LASER, MAV_FRAME_BODY_FRD, oid,
                                              b[0], b[1], b[2], 0.0, args.range)
            sent += 1
        if now - last_scan >= 0.1:
            last_scan = now
            max_cm = int(args.range * 100)
            dists = scan(p, yaw_of(q), obstacles, 10, max_cm)
            dst.mav.obstacle_distance_send(m.time_boot_ms * 1000, MAV_DISTANCE_SENSOR_LASER, dists, int(INCREMENT_DEG),
                                           10, max_cm, INCREMENT_DEG, 0.0, MAV_FRAME_BODY_FRD)
    print(f"proximity: {sent} OBSTACLE_DISTANCE_3D sent", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
