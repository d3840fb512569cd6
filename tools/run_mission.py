#!/usr/bin/env python3
"""Fly a QGC .plan headless: `fieldpilot sim` and `fieldpilot bridge` as separate processes
over loopback UDP, the mission uploaded to the sim and started with MAV_CMD_MISSION_START
addressed to the bridge, which flies it with avoidance. Exits 0 only if every mission item
was reached, nothing collided, and (for missions that end with a landing) the vehicle
landed and disarmed.

    python3 tools/run_mission.py missions/forest_crossing.plan --world missions/worlds/forest_crossing.toml

Options: --speed (sim speed factor, lockstep; default 10), --timeout (wall s, default 120),
--bridge-arg (repeatable, passed to the bridge, e.g. --bridge-arg=--hessian), --sim-arg
(repeatable, passed to the sim, e.g. --sim-arg=--estimate=uwb), --tlog FILE,
--stale-after S (test hook: after S wall seconds of mission, fail the sim's proximity
sensor with MAV_CMD_INJECT_FAILURE, as PX4's `failure distance_sensor off`, and expect the
bridge to command Hold; exits 0 only if it does).
"""
import argparse
import json
import os
import random
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fpmav  # noqa: E402  (selects MAVLink 2 before pymavlink is imported)
from pymavlink import mavutil  # noqa: E402

MC = mavutil.mavlink
BRIDGE = 196


def launch(world, speed="10", bridge_args=(), tlog=None, loss=0.0, sim_args=(), proxy_args=()):
    """`fieldpilot sim` (one vehicle, lockstep) and `fieldpilot bridge` as subprocesses, and a
    pymavlink connection on the sim's GCS link; returns (gcs, sim, bridge, proxy) once the
    bridge's heartbeat has come through the sim. With `loss` > 0 the bridge talks to the sim
    through tools/faultproxy.py dropping that share of datagrams each way (seeded)."""
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=245, source_component=190)
    gcs_port = gcs.port.getsockname()[1]
    sim_cmd = [fpmav.fieldpilot_binary(), "sim", "--world", world, "--vehicles", "1", "--lockstep", "--speed", speed,
               "--onboard-port", "0", "--gcs-port", "0", "--onboard-remote", str(fpmav.free_udp_port()),
               "--gcs-remote", str(gcs_port)] + (["--tlog", tlog] if tlog else []) + list(sim_args)
    sim = subprocess.Popen(sim_cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sim.started_with = []  # the lines read here, kept for --log-dir
    onboard = None
    for line in sim.stdout:
        sim.started_with.append(line)
        if " onboard " in line:
            onboard = line.split()[5]
        if " gcs " in line:
            gcs.sim_gcs_addr = line.split()[5]
        if line.strip() == "fieldpilot sim: ready":
            break
    if onboard is None:
        raise RuntimeError("the sim did not start")
    proxy = None
    if loss > 0 or proxy_args:
        proxy = subprocess.Popen([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "faultproxy.py"),
                                  "--to", onboard, "--loss", str(loss), "--seed", "1"] + list(proxy_args),
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        onboard = proxy.stdout.readline().split()[-1]
    bridge = subprocess.Popen([fpmav.fieldpilot_binary(), "bridge", "--autopilot", f"udpout://{onboard}", "--sysid", "1"]
                              + list(bridge_args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if gcs.wait_heartbeat(timeout=10) is None:
        raise RuntimeError("no heartbeat from the sim")
    # The GCS link streams attitude and positions at 50 Hz simulated (PX4 SITL's rates), 500 Hz
    # of wall time each at 10x. This script reads none of them: 2 Hz, asked as a ground station
    # asks, so it parses less (it did not measurably change the machine's UDP receive drops).
    for mid in (MC.MAVLINK_MSG_ID_ATTITUDE, MC.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                MC.MAVLINK_MSG_ID_LOCAL_POSITION_NED, MC.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        if fpmav.command(gcs, MC.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 500_000) != MC.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"the sim did not slow message {mid} on the GCS link")
    if fpmav.wait(gcs, "HEARTBEAT", timeout=10, cond=lambda h: h.get_srcComponent() == BRIDGE) is None:
        out = bridge.communicate(timeout=5)[0] if bridge.poll() is not None else ""
        raise RuntimeError("no heartbeat from the bridge " + out)
    return gcs, sim, bridge, proxy


def flood(sock, addr, rate, done):
    """Junk at `rate` datagrams/s from the GCS's own socket (so the sim keeps answering it):
    random bytes, truncated frames and valid heartbeats, seeded."""
    rng = random.Random(7)
    hb = bytes(fpmav.mavutil.mavlink.MAVLink(None, srcSystem=250, srcComponent=190).heartbeat_encode(6, 8, 0, 0, 0).pack(
        fpmav.mavutil.mavlink.MAVLink(None, srcSystem=250, srcComponent=190)))
    period, sent, t0 = 1.0 / rate, 0, time.time()
    while not done.is_set():
        k = sent % 3
        data = hb if k == 0 else (hb[: rng.randrange(1, len(hb))] if k == 1 else bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))))
        try:
            sock.sendto(data, addr)
        except OSError:
            pass
        sent += 1
        lag = t0 + sent * period - time.time()
        if lag > 0:
            time.sleep(lag)
    print(f"run_mission: flooded the GCS port with {sent} datagrams in {time.time() - t0:.1f} s")


def stop(*procs, log_dir=None):
    """SIGINT (summaries printed, tlogs flushed), then kill after 10 s; prints the last lines
    each process wrote (the sim's, the bridge's and the proxy's counters) and, with `log_dir`,
    writes each one's whole output there (sim.log, bridge.log, proxy.log)."""
    for p, name in zip(procs, ("bridge", "proxy", "sim")):
        if p is None:
            continue
        out = ""
        if p.poll() is None:
            p.send_signal(2)
            try:
                out = p.communicate(timeout=10)[0] or ""
            except subprocess.TimeoutExpired:
                p.kill()
                out = p.communicate()[0] or ""
        else:
            out = p.communicate()[0] or ""
        if log_dir:
            os.makedirs(log_dir, exist_ok=True)
            with open(os.path.join(log_dir, f"{name}.log"), "a") as f:
                f.write("".join(getattr(p, "started_with", [])) + out)
        for line in out.strip().splitlines()[-3:]:
            print(f"  | {line}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plan")
    ap.add_argument("--world", required=True)
    ap.add_argument("--speed", default="10")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--bridge-arg", action="append", default=[])
    ap.add_argument("--sim-arg", action="append", default=[],
                    help="passed to the sim, e.g. --sim-arg=--estimate=uwb --sim-arg=--wind=1,90")
    ap.add_argument("--tlog")
    ap.add_argument("--stale-after", type=float)
    ap.add_argument("--loss", type=float, default=0.0, help="datagram loss between bridge and sim (fault proxy)")
    ap.add_argument("--proxy-arg", action="append", default=[], help="more fault proxy options, e.g. --proxy-arg=--dup=0.05")
    ap.add_argument("--flood-gcs", type=float, default=0.0,
                    help="test hook: send this many junk datagrams per second to the sim's GCS port during the mission")
    ap.add_argument("--restart-bridge-after", type=int, help="test hook: kill the bridge once this item is reached, "
                    "expect the sim to fall back to Hold, start a new bridge and MISSION_START again")
    ap.add_argument("--gcs-loss-after", type=int, help="test hook: heartbeat as a GCS (20/s) until this item is "
                    "reached, then go silent; with --dll-act 1 expect Hold, the bridge to yield and stay off, then come "
                    "back and MISSION_START again")
    ap.add_argument("--dll-act", type=int, default=0, help="NAV_DLL_ACT for --gcs-loss-after (0 none, 1 Hold)")
    ap.add_argument("--report", help="write the outcome here as JSON: items reached, collision, how it ended")
    ap.add_argument("--log-dir", help="keep every process's whole output here (sim.log, bridge.log, proxy.log)")
    ap.add_argument("--stop-on-handback", action="store_true",
                    help="end (exit 1) as soon as the bridge hands the vehicle back on no progress")
    a = ap.parse_args(argv)
    report = {"items": 0, "reached": [], "outcome": "error", "texts": []}
    try:
        return run(a, report)
    finally:
        if a.report:
            with open(a.report, "w") as f:
                json.dump(report, f, indent=1)


def run(a, report):
    try:
        items = fpmav.load_plan(a.plan)
    except (fpmav.PlanError, OSError) as e:
        print(f"run_mission: {e}", file=sys.stderr)
        return 2
    report["items"] = len(items)
    gcs = sim = bridge = proxy = None
    try:
        # A lost state or setpoint costs one lockstep re-send (20 ms wall), not the timeout.
        sim_args = list(a.sim_arg)
        gcs, sim, bridge, proxy = launch(a.world, a.speed, a.bridge_arg, a.tlog, a.loss, sim_args, a.proxy_arg)
        bridge_target = bridge.args[3].split("://", 1)[1]
        gcs_heartbeats = a.gcs_loss_after is not None
        last_hb = 0.0
        if gcs_heartbeats:
            gcs.mav.heartbeat_send(MC.MAV_TYPE_GCS, MC.MAV_AUTOPILOT_INVALID, 0, 0, MC.MAV_STATE_ACTIVE)
            for name, value in (("COM_DL_LOSS_T", 20.0), ("NAV_DLL_ACT", float(a.dll_act))):
                ptype = MC.MAV_PARAM_TYPE_INT32 if name == "NAV_DLL_ACT" else MC.MAV_PARAM_TYPE_REAL32
                if not fpmav.set_param(gcs, name, value, ptype):
                    print(f"run_mission: {name} not set", file=sys.stderr)
                    return 1
        if a.stale_after is not None and not fpmav.set_param(gcs, "SYS_FAILURE_EN", 1, MC.MAV_PARAM_TYPE_INT32):
            print("run_mission: SYS_FAILURE_EN not set", file=sys.stderr)
            return 1
        if fpmav.upload_mission(gcs, items) != MC.MAV_MISSION_ACCEPTED:
            print("run_mission: the sim refused the mission", file=sys.stderr)
            return 1
        # The command and its ACK cross the fault proxy: under --loss each try fails one time in
        # 1 / (1 - (1 - loss)^2) (10 at 5 %), so MAVSDK's three tries went unanswered about once
        # in a thousand missions (seen twice under --loss 0.05: none of the three answered); as
        # many tries as that loss needs.
        tries = fpmav.tries_for(a.loss)
        result = fpmav.command(gcs, MC.MAV_CMD_MISSION_START, 0, 0, target=(1, BRIDGE), tries=tries)
        if result != 0:
            # None: no COMMAND_ACK in `tries` tries.
            what = "did not answer MISSION_START" if result is None else f"refused MISSION_START ({result})"
            print(f"run_mission: the bridge {what}", file=sys.stderr)
            return 1
        flood_stop = threading.Event()
        if a.flood_gcs > 0:
            host, port = gcs.sim_gcs_addr.rsplit(":", 1)
            threading.Thread(target=flood, args=(gcs.port, (host, int(port)), a.flood_gcs, flood_stop), daemon=True).start()
        reached, lands = set(), items[-1]["command"] == MC.MAV_CMD_NAV_LAND
        t0 = time.time()
        deadline = t0 + a.timeout
        stale_sent = False
        while time.time() < deadline:
            if gcs_heartbeats and time.time() - last_hb > 0.05:
                last_hb = time.time()
                gcs.mav.heartbeat_send(MC.MAV_TYPE_GCS, MC.MAV_AUTOPILOT_INVALID, 0, 0, MC.MAV_STATE_ACTIVE)
            if a.stale_after is not None and not stale_sent and time.time() - t0 > a.stale_after:
                # The proximity sensor fails (every link): the bridge's obstacle input dies.
                # (SET_MESSAGE_INTERVAL would only change the GCS link's streams, as in PX4.)
                result = fpmav.command(gcs, MC.MAV_CMD_INJECT_FAILURE, 7, 1, 0)
                if result != MC.MAV_RESULT_ACCEPTED:
                    print(f"run_mission: INJECT_FAILURE answered {result}", file=sys.stderr)
                    return 1
                print("run_mission: distance sensor failed")
                stale_sent = True
            msg = fpmav.wait(gcs, ["MISSION_ITEM_REACHED", "MISSION_CURRENT", "STATUSTEXT", "HEARTBEAT", "FIELDPILOT_COLLISION"],
                             timeout=5)
            if msg is None:
                continue
            kind = msg.get_type()
            report["reached"] = sorted(reached)
            if kind == "STATUSTEXT":
                print(f"[{msg.get_srcSystem()}:{msg.get_srcComponent()}] {msg.text}")
                report["texts"].append(f"[{msg.get_srcSystem()}:{msg.get_srcComponent()}] {msg.text}")
                if "Collision" in msg.text:
                    report["outcome"] = "collision"
                    return 1
                if a.stop_on_handback and "handed back" in msg.text:
                    report["outcome"] = "handed_back"
                    print(f"run_mission: handed back; reached {sorted(reached)} of {len(items)}", file=sys.stderr)
                    return 1
                if stale_sent and "stale data" in msg.text and "holding" in msg.text:
                    hb = fpmav.wait(gcs, "HEARTBEAT", timeout=10,
                                    cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == (4 << 16) | (3 << 24))
                    print("run_mission: hold commanded on stale input" if hb else "run_mission: no hold")
                    return 0 if hb else 1
            elif kind == "MISSION_CURRENT" and msg.get_srcComponent() == 1 and reached:
                # MISSION_ITEM_REACHED is sent once and can be lost; the autopilot's streamed
                # MISSION_CURRENT (which the bridge keeps up to date) shows the same progress.
                for k in range(min(msg.seq, len(items))):
                    if k not in reached:
                        reached.add(k)
                        print(f"run_mission: item {k} reached (from MISSION_CURRENT {msg.seq}, {time.time() - t0:.1f} s wall)")
            elif kind == "MISSION_ITEM_REACHED" and msg.get_srcComponent() == BRIDGE:
                reached.add(msg.seq)
                print(f"run_mission: item {msg.seq} reached ({time.time() - t0:.1f} s wall)")
                if a.gcs_loss_after is not None and msg.seq == a.gcs_loss_after and gcs_heartbeats:
                    gcs_heartbeats = False
                    a.gcs_loss_after = None
                    print("run_mission: the GCS goes silent")
                    want = "holding" if a.dll_act == 1 else "no action"
                    fs = fpmav.wait(gcs, "STATUSTEXT", timeout=20, cond=lambda t: "data link lost" in t.text)
                    if fs is None or want not in fs.text:
                        print(f"run_mission: no data link loss failsafe ({fs and fs.text})", file=sys.stderr)
                        return 1
                    print(f"[1:1] {fs.text}")
                    if a.dll_act == 1:
                        yielded = fpmav.wait(gcs, "STATUSTEXT", timeout=10, cond=lambda t: "preempted" in t.text)
                        if yielded is None:
                            print("run_mission: the bridge did not yield to the failsafe", file=sys.stderr)
                            return 1
                        print(f"[1:196] {yielded.text}")
                        # 2 s of wall time (20 s simulated): the vehicle stays in Hold, nobody
                        # takes it back into OFFBOARD.
                        until = time.time() + 2.0
                        while time.time() < until:
                            hb = fpmav.wait(gcs, "HEARTBEAT", timeout=2, cond=lambda h: h.get_srcComponent() == 1)
                            if hb is None or hb.custom_mode != (4 << 16) | (3 << 24):
                                print("run_mission: the vehicle left Hold while the GCS was away", file=sys.stderr)
                                return 1
                        print("run_mission: holding while the GCS is away; the GCS comes back")
                        gcs_heartbeats = True
                        gcs.mav.heartbeat_send(MC.MAV_TYPE_GCS, MC.MAV_AUTOPILOT_INVALID, 0, 0, MC.MAV_STATE_ACTIVE)
                        back = fpmav.wait(gcs, "STATUSTEXT", timeout=10, cond=lambda t: "regained" in t.text)
                        if back is None:
                            print("run_mission: no 'Data link regained'", file=sys.stderr)
                            return 1
                        print(f"[1:1] {back.text}")
                        if fpmav.command(gcs, MC.MAV_CMD_MISSION_START, 0, 0, target=(1, BRIDGE), tries=tries) != 0:
                            return 1
                        print("run_mission: MISSION_START again")
                if a.restart_bridge_after is not None and msg.seq == a.restart_bridge_after and bridge is not None:
                    # The last attitude setpoint stays in force for COM_OF_LOSS_T after its
                    # sender dies (PX4 too): keep that short among obstacles.
                    if not fpmav.set_param(gcs, "COM_OF_LOSS_T", 0.2):
                        print("run_mission: COM_OF_LOSS_T not set", file=sys.stderr)
                        return 1
                    bridge.kill()
                    bridge.communicate()
                    hold = fpmav.wait(gcs, "HEARTBEAT", timeout=20,
                                      cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == (4 << 16) | (3 << 24))
                    if hold is None:
                        print("run_mission: no Hold after the bridge died", file=sys.stderr)
                        return 1
                    print("run_mission: bridge killed, the autopilot holds; starting a new bridge")
                    bridge = subprocess.Popen([fpmav.fieldpilot_binary(), "bridge", "--autopilot", f"udpout://{bridge_target}",
                                               "--sysid", "1"] + a.bridge_arg, stdout=subprocess.PIPE,
                                              stderr=subprocess.STDOUT, text=True)
                    if fpmav.wait(gcs, "HEARTBEAT", timeout=10, cond=lambda h: h.get_srcComponent() == BRIDGE) is None:
                        return 1
                    if fpmav.command(gcs, MC.MAV_CMD_MISSION_START, 0, 0, target=(1, BRIDGE), tries=tries) != 0:
                        return 1
                    a.restart_bridge_after = None
                if reached >= set(range(len(items))) and not lands:
                    report["outcome"] = "complete"
                    return 1 if a.stale_after is not None else 0
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and lands and reached >= set(range(len(items) - 1)):
                # Landed and disarmed after every earlier item: the land item is done (its own
                # MISSION_ITEM_REACHED may have been lost).
                if not msg.base_mode & MC.MAV_MODE_FLAG_SAFETY_ARMED:
                    report["reached"] = sorted(reached | {len(items) - 1})
                    report["outcome"] = "complete"
                    print(f"run_mission: landed and disarmed, mission complete ({time.time() - t0:.1f} s wall)")
                    if a.stale_after is not None:
                        print("run_mission: the mission ended before the bridge held on stale input", file=sys.stderr)
                        return 1
                    return 0
        report["outcome"] = "timeout"
        print(f"run_mission: timed out; reached {sorted(reached)} of {len(items)}", file=sys.stderr)
        return 1
    except RuntimeError as e:
        print(f"run_mission: {e}", file=sys.stderr)
        return 2
    finally:
        if "flood_stop" in locals():
            flood_stop.set()
            time.sleep(0.05)
        stop(bridge, proxy, sim, log_dir=a.log_dir)
        if gcs is not None:
            gcs.close()


if __name__ == "__main__":
    sys.exit(main())
