#!/usr/bin/env python3
"""Live state of one vehicle, a line every half second: mode, armed, landed state, local
position, speed, nearest obstacle, and fieldpilot's APF status when a bridge is flying it.

    python3 tools/watch.py                      # listen where QGC listens (udpin 14550)
    python3 tools/watch.py --url udpin:127.0.0.1:14550 --sysid 2 --count 10
"""
import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fpmav  # noqa: E402,F401  (MAVLink 2 before pymavlink)
import fpdialect  # noqa: E402
from pymavlink import mavutil  # noqa: E402

PX4_MODES = {(1, 0): "Manual", (2, 0): "Altitude", (3, 0): "Position", (6, 0): "Offboard", (7, 0): "Stabilized",
             (4, 2): "Takeoff", (4, 3): "Hold", (4, 4): "Mission", (4, 5): "Return", (4, 6): "Land"}
LANDED = {0: "?", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="udpin:127.0.0.1:14550")
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--count", type=int, default=0, help="stop after this many lines (0 = forever)")
    ap.add_argument("--timeout", type=float, default=10.0, help="give up without a heartbeat (s)")
    a = ap.parse_args(argv)
    m = mavutil.mavlink_connection(a.url, source_system=246, source_component=190)
    fp = fpdialect.load()
    m.mav = fp.MAVLink(m, srcSystem=246, srcComponent=190)
    m.mav.robust_parsing = True
    st = {}
    lines, next_print, last_rx = 0, time.time() + 0.5, time.time()
    while a.count == 0 or lines < a.count:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == a.sysid:
            last_rx = time.time()
            st[(msg.get_type(), msg.get_srcComponent())] = msg
        elif time.time() - last_rx > a.timeout:
            print(f"watch: nothing from system {a.sysid} for {a.timeout:.0f} s", file=sys.stderr)
            return 1
        if time.time() < next_print or ("HEARTBEAT", 1) not in st:
            continue
        next_print += 0.5
        hb = st[("HEARTBEAT", 1)]
        mode = PX4_MODES.get(((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF), hex(hb.custom_mode))
        armed = "armed" if hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
        ext = st.get(("EXTENDED_SYS_STATE", 1))
        pos = st.get(("LOCAL_POSITION_NED", 1))
        line = f"sys {a.sysid}: {mode:<9} {armed:<8} {LANDED.get(ext.landed_state, '?') if ext else '?':<10}"
        if pos:
            line += f" NED ({pos.x:6.2f}, {pos.y:6.2f}, {pos.z:6.2f}) m {math.sqrt(pos.vx**2 + pos.vy**2 + pos.vz**2):4.2f} m/s"
        apf = st.get(("FIELDPILOT_APF_STATUS", 196))
        if apf:
            line += f" | APF: {apf.obstacle_count} obstacles, nearest {apf.nearest_obstacle_distance:.2f} m"
        print(line, flush=True)
        lines += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
