"""Mission-level tests of `fieldpilot sim` through pymavlink, over real UDP on loopback with
ephemeral ports. Run by the README's test command (pytest, in the virtual environment the
test command makes). Every wait is bounded; nothing sleeps and then asserts."""
import math
import os
import tempfile
import time

import fpmav  # first: selects MAVLink 2 + ardupilotmega before pymavlink is imported
from pymavlink import mavutil

MC = mavutil.mavlink


def home_of(m):
    assert fpmav.command(m, MC.MAV_CMD_REQUEST_MESSAGE, MC.MAVLINK_MSG_ID_HOME_POSITION) == 0
    h = fpmav.wait(m, "HOME_POSITION", timeout=5)
    assert h is not None
    return h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3


def offset(home, north_m, east_m):
    lat, lon, _ = home
    return (lat + math.degrees(north_m / 6371000.0),
            lon + math.degrees(east_m / (6371000.0 * math.cos(math.radians(lat)))))


def test_three_waypoint_plan_flies_in_lockstep_faster_than_real_time():
    with fpmav.Sim("--lockstep", "--speed", "20") as sim:
        m = sim.mav
        home = home_of(m)
        wps = [offset(home, 2.0, 0.0), offset(home, 2.0, 2.0), offset(home, 0.0, 2.0)]
        with tempfile.TemporaryDirectory() as d:
            plan = os.path.join(d, "square.plan")
            fpmav.write_plan(plan, [(la, lo, 2.0) for la, lo in wps], home=home)
            items = fpmav.load_plan(plan)
        assert fpmav.upload_mission(m, items) == MC.MAV_MISSION_ACCEPTED
        back = fpmav.download_mission(m)
        assert [(i.x, i.y) for i in back] == [(i["x"], i["y"]) for i in items]
        t_wall0 = time.time()
        t_sim0 = fpmav.wait(m, "SYSTEM_TIME", timeout=5).time_boot_ms
        assert fpmav.command(m, MC.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert fpmav.command(m, MC.MAV_CMD_MISSION_START, 0, 0) == 0
        reached = set()
        complete = False
        deadline = time.time() + 60
        while time.time() < deadline and not (complete and reached == {0, 1, 2}):
            msg = fpmav.wait(m, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"], timeout=5)
            assert msg is not None, "no mission progress"
            if msg.get_type() == "MISSION_ITEM_REACHED":
                reached.add(msg.seq)
            elif msg.mission_state == fpmav.MISSION_STATE_COMPLETE:
                complete = True
        assert reached == {0, 1, 2} and complete
        pos = fpmav.wait(m, "GLOBAL_POSITION_INT", timeout=5)
        assert abs(pos.lat * 1e-7 - wps[2][0]) < 3e-6 and abs(pos.lon * 1e-7 - wps[2][1]) < 3e-6
        assert fpmav.command(m, MC.MAV_CMD_NAV_LAND) == 0
        hb = fpmav.wait(m, "HEARTBEAT", timeout=30, cond=lambda h: not h.base_mode & MC.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None, "did not land and disarm"
        ext = fpmav.wait(m, "EXTENDED_SYS_STATE", timeout=5)
        assert ext.landed_state == MC.MAV_LANDED_STATE_ON_GROUND
        t_sim1 = fpmav.wait(m, "SYSTEM_TIME", timeout=5).time_boot_ms
        sim_s, wall_s = (t_sim1 - t_sim0) / 1000.0, time.time() - t_wall0
        assert sim_s > 2.0 * wall_s, f"{sim_s:.1f} s simulated in {wall_s:.1f} s"


def test_bad_missions_get_the_mission_ack_error_codes():
    with fpmav.Sim("--speed", "5") as sim:
        m = sim.mav
        home = home_of(m)
        la, lo = offset(home, 1.0, 0.0)
        good = dict(command=16, frame=3, param1=0, param2=0.3, param3=0, param4=math.nan,
                    x=int(la * 1e7), y=int(lo * 1e7), z=2.0, autocontinue=1)
        assert fpmav.upload_mission(m, [dict(good, frame=1)]) == MC.MAV_MISSION_UNSUPPORTED_FRAME
        assert fpmav.upload_mission(m, [good, dict(good, command=183)]) == MC.MAV_MISSION_UNSUPPORTED
        assert fpmav.upload_mission(m, [dict(good, x=950000000)]) == MC.MAV_MISSION_INVALID_PARAM5_X
        m.mav.mission_count_send(1, 1, 65535, 0)
        ack = fpmav.wait(m, "MISSION_ACK", timeout=3)
        assert ack.type == MC.MAV_MISSION_NO_SPACE
        # Nothing half-uploaded was kept, and MISSION_START without a mission is denied.
        assert len(fpmav.download_mission(m)) == 0
        assert fpmav.command(m, MC.MAV_CMD_MISSION_START, 0, 0) == MC.MAV_RESULT_DENIED


def test_parameters_read_set_and_refuse_bad_values():
    with fpmav.Sim("--speed", "5") as sim:
        m = sim.mav
        m.mav.param_request_list_send(1, 1)
        first = fpmav.wait(m, "PARAM_VALUE", timeout=3)
        names = {first.param_id}
        while len(names) < first.param_count:
            p = fpmav.wait(m, "PARAM_VALUE", timeout=3)
            assert p is not None
            names.add(p.param_id)
        assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "NAV_ACC_RAD", "MPC_XY_CRUISE"} <= names
        m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.5, MC.MAV_PARAM_TYPE_REAL32)
        p = fpmav.wait(m, "PARAM_VALUE", timeout=3, cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert abs(p.param_value - 1.5) < 1e-6
        m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", float("nan"), MC.MAV_PARAM_TYPE_REAL32)
        p = fpmav.wait(m, "PARAM_VALUE", timeout=3, cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert abs(p.param_value - 1.5) < 1e-6, "NaN refused, value unchanged"
        m.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
        p = fpmav.wait(m, "PARAM_VALUE", timeout=3, cond=lambda p: p.param_id == "COM_OF_LOSS_T")
        assert abs(p.param_value - 1.0) < 1e-6


def attitude_setpoint(m, thrust, q=(1.0, 0.0, 0.0, 0.0), boot_ms=0):
    m.mav.set_attitude_target_send(boot_ms, 1, 1, 7, list(q), 0, 0, 0, thrust)


def test_offboard_needs_a_fresh_setpoint_rejects_bad_ones_and_falls_back_to_hold():
    with fpmav.Sim("--speed", "2") as sim:
        m = sim.mav
        m.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
        hover = fpmav.wait(m, "PARAM_VALUE", timeout=3, cond=lambda p: p.param_id == "MPC_THR_HOVER").param_value
        thrust = hover + 0.03  # a gentle climb: the 1 s loss timeout must not reach the ceiling
        assert fpmav.command(m, MC.MAV_CMD_DO_SET_MODE, 1, 6, 0) == MC.MAV_RESULT_TEMPORARILY_REJECTED
        assert fpmav.command(m, MC.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        attitude_setpoint(m, thrust)
        assert fpmav.command(m, MC.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
        # Climb on attitude setpoints at 20 Hz (simulated); a NaN and a non-unit quaternion
        # are refused and counted, never applied.
        attitude_setpoint(m, float("nan"))
        attitude_setpoint(m, thrust, q=(0.9, 0.0, 0.0, 0.0))
        warn = fpmav.wait(m, "STATUSTEXT", timeout=3, cond=lambda s: "Setpoint rejected" in s.text)
        assert warn is not None
        climbed = None
        t_end = time.time() + 10
        while time.time() < t_end:
            attitude_setpoint(m, thrust)
            pos = fpmav.wait(m, "LOCAL_POSITION_NED", timeout=1)
            hb = fpmav.wait(m, "HEARTBEAT", timeout=0.05)
            if hb is not None:
                assert hb.custom_mode == (6 << 16), "stays in OFFBOARD while fed"
            if pos is not None and pos.z < -0.5:
                climbed = pos.z
                break
        assert climbed is not None, "did not climb"
        # Stop feeding: after COM_OF_LOSS_T (1 s) PX4 falls back; here to Hold (AUTO.LOITER).
        hb = fpmav.wait(m, "HEARTBEAT", timeout=5, cond=lambda h: h.custom_mode == (4 << 16) | (3 << 24))
        assert hb is not None, "no fallback to Hold"
        # PX4 reports MAV_STATE_CRITICAL while a failsafe is in force (streams/HEARTBEAT.hpp):
        # still flying (not EMERGENCY, the crash status), and a companion can tell the
        # failsafe's Hold from a pilot's (issue #17).
        assert hb.system_status == MC.MAV_STATE_CRITICAL, "the failsafe's Hold, still flying, no crash"


def test_commands_are_acked_unsupported_or_refused_and_other_systems_ignored():
    with fpmav.Sim("--speed", "5") as sim:
        m = sim.mav
        assert fpmav.command(m, MC.MAV_CMD_DO_SET_SERVO, 1, 1500) == MC.MAV_RESULT_UNSUPPORTED
        assert fpmav.command(m, MC.MAV_CMD_NAV_TAKEOFF) == MC.MAV_RESULT_TEMPORARILY_REJECTED, "not armed"
        assert fpmav.command(m, MC.MAV_CMD_DO_SET_MODE, 1, 1, 0) == MC.MAV_RESULT_TEMPORARILY_REJECTED, "no RC"
        assert fpmav.command(m, MC.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert fpmav.command(m, MC.MAV_CMD_DO_MOTOR_TEST, 1, 0, 0.5, 1) == MC.MAV_RESULT_DENIED, "armed"
        # Addressed to system 7: not acted on, no ACK.
        assert fpmav.command(m, MC.MAV_CMD_COMPONENT_ARM_DISARM, 0, target=(7, 1), timeout=1.0) is None
        hb = fpmav.wait(m, "HEARTBEAT", timeout=3)
        assert hb.base_mode & MC.MAV_MODE_FLAG_SAFETY_ARMED
        assert fpmav.command(m, MC.MAV_CMD_SET_MESSAGE_INTERVAL, MC.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, -1) == 0
        assert fpmav.command(m, MC.MAV_CMD_SET_MESSAGE_INTERVAL, MC.MAVLINK_MSG_ID_DISTANCE_SENSOR, 100000) == 0
        ds = fpmav.wait(m, "DISTANCE_SENSOR", timeout=3)
        assert ds is not None and ds.max_distance == 200
        # A command id in no MAVLink XML: still answered, UNSUPPORTED (rust-mavlink cannot
        # decode it; the sim answers from the raw frame).
        m.mav.command_long_send(1, 1, 42999, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = fpmav.wait(m, "COMMAND_ACK", timeout=3, cond=lambda a: a.command == 42999)
        assert ack is not None and ack.result == MC.MAV_RESULT_UNSUPPORTED
        assert ack.target_system == 245 and ack.target_component == 190
        assert fpmav.command(m, 42999, target=(7, 1), timeout=1.0) is None, "not for us: no answer"


def test_tlogs_are_readable_by_pymavlink_one_per_link_kind():
    # `--tlog` holds the GCS links (what QGC's own tlog holds), `--tlog-onboard` the onboard
    # links; this client talks on the onboard link, so its command is in that log only.
    def counts(path):
        log = mavutil.mavlink_connection(path)
        out = {}
        while True:
            msg = log.recv_match()
            if msg is None:
                return out
            out[msg.get_type()] = out.get(msg.get_type(), 0) + 1

    with tempfile.TemporaryDirectory() as d:
        gcs_path, onboard_path = os.path.join(d, "gcs.tlog"), os.path.join(d, "onboard.tlog")
        with fpmav.Sim("--speed", "10", "--tlog", gcs_path, "--tlog-onboard", onboard_path) as sim:
            assert fpmav.wait(sim.mav, "ATTITUDE", timeout=3) is not None
            fpmav.command(sim.mav, MC.MAV_CMD_REQUEST_MESSAGE, MC.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            fpmav.wait(sim.mav, "SYSTEM_TIME", timeout=5, cond=lambda s: s.time_boot_ms > 3000)
        onboard, gcs = counts(onboard_path), counts(gcs_path)
        assert onboard.get("HEARTBEAT", 0) >= 2 and onboard.get("ATTITUDE", 0) > 50
        assert onboard.get("COMMAND_LONG", 0) >= 1 and onboard.get("AUTOPILOT_VERSION", 0) >= 1
        assert gcs.get("HEARTBEAT", 0) >= 2 and gcs.get("COMMAND_LONG", 0) == 0
        assert "ODOMETRY" in onboard and "ODOMETRY" not in gcs, "ODOMETRY streams on the onboard link only"


def test_gcs_link_signing_accepts_the_key_and_drops_everything_else():
    # `--signing-key FILE` (a passphrase here; its SHA-256 is the key, as with MAVProxy's
    # `signing setup`): the sim signs what it sends on the GCS link and drops frames from the
    # ground that are unsigned or signed with another key.
    import hashlib
    import re
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        key_file = os.path.join(d, "key")
        with open(key_file, "w") as f:
            f.write("fieldpilot test passphrase\n")
        key = hashlib.sha256(b"fieldpilot test passphrase").digest()
        gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=245, source_component=190)
        gcs.setup_signing(key, sign_outgoing=True)
        cmd = [fpmav.fieldpilot_binary(), "sim", "--speed", "5", "--onboard-port", "0", "--gcs-port", "0",
               "--onboard-remote", str(fpmav.free_udp_port()), "--gcs-remote", str(gcs.port.getsockname()[1]),
               "--signing-key", key_file]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            gcs_addr = None
            for line in proc.stdout:
                m = re.search(r" gcs (\S+) ->", line)
                if m:
                    gcs_addr = m.group(1)
                if line.strip() == "fieldpilot sim: ready":
                    break
            assert gcs_addr
            hb = fpmav.wait(gcs, "HEARTBEAT", timeout=5, cond=lambda h: h.get_srcComponent() == 1)
            assert hb is not None and gcs.mav.signing.goodsig_count > 0, "the sim's frames carry good signatures"
            # Unsigned, and signed with another key, from other sockets: dropped, never acted on.
            intruders = []
            for k in (None, hashlib.sha256(b"wrong").digest()):
                c = mavutil.mavlink_connection(f"udpout:{gcs_addr}", source_system=250, source_component=190)
                if k is not None:
                    c.setup_signing(k, sign_outgoing=True)
                c.mav.command_long_send(1, 1, MC.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                intruders.append(c)
            assert fpmav.wait(gcs, "COMMAND_ACK", timeout=1.5) is None, "nothing answered the intruders"
            hb = fpmav.wait(gcs, "HEARTBEAT", timeout=3, cond=lambda h: h.get_srcComponent() == 1)
            assert hb is not None and not hb.base_mode & MC.MAV_MODE_FLAG_SAFETY_ARMED
            # The keyholder is obeyed.
            assert fpmav.command(gcs, MC.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            for c in intruders:
                c.close()
        finally:
            proc.send_signal(2)
            out = proc.communicate(timeout=10)[0]
            gcs.close()
        m = re.search(r"(\d+) unsigned, (\d+) bad signature", out)
        assert m and int(m.group(1)) >= 1 and int(m.group(2)) >= 1, out


def test_an_injected_distance_sensor_failure_silences_proximity_until_cleared():
    # PX4's failure injection (MAVSDK failure.inject, `failure distance_sensor off`): denied
    # unless SYS_FAILURE_EN = 1; the distance sensor (unit 7) off (type 1), then ok (type 0).
    with fpmav.Sim() as sim:
        m = sim.mav
        assert fpmav.wait(m, "OBSTACLE_DISTANCE", timeout=5) is not None
        assert fpmav.command(m, MC.MAV_CMD_INJECT_FAILURE, 7, 1, 0) == MC.MAV_RESULT_DENIED
        assert fpmav.set_param(m, "SYS_FAILURE_EN", 1, MC.MAV_PARAM_TYPE_INT32)
        assert fpmav.command(m, MC.MAV_CMD_INJECT_FAILURE, 4, 1, 0) == MC.MAV_RESULT_UNSUPPORTED, "GPS: not simulated"
        assert fpmav.command(m, MC.MAV_CMD_INJECT_FAILURE, 7, 1, 0) == MC.MAV_RESULT_ACCEPTED
        failed_ms = fpmav.wait(m, "ATTITUDE", timeout=5).time_boot_ms
        # One second of wall time (50 scans' worth): none newer than the failure.
        deadline = time.time() + 1.0
        while time.time() < deadline:
            d = fpmav.wait(m, "OBSTACLE_DISTANCE", timeout=deadline - time.time())
            assert d is None or d.time_usec // 1000 <= failed_ms, "a scan after the failure"
        assert fpmav.command(m, MC.MAV_CMD_REQUEST_MESSAGE, MC.MAVLINK_MSG_ID_OBSTACLE_DISTANCE) == MC.MAV_RESULT_DENIED
        assert fpmav.command(m, MC.MAV_CMD_INJECT_FAILURE, 7, 0, 0) == MC.MAV_RESULT_ACCEPTED
        assert fpmav.wait(m, "OBSTACLE_DISTANCE", timeout=5) is not None, "the sensor is back"
