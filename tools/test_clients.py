"""Real clients nobody here wrote fly `fieldpilot sim` as they would fly PX4 SITL (issue #13):
MAVSDK (the `mavsdk` package: MAVSDK's C++ core through its native binding) and MAVProxy
(headless, driven through its console as a person types), each over real UDP on loopback,
ephemeral ports, every wait bounded. QGroundControl's own plans are read from
../shared/qgc-plans/ (data from QGC's repository; not copied here).

Faster than real time (`--speed 20`, `--speed 10`) a real-time client's timers are slow in
simulated time: MAVSDK re-sends offboard setpoints at 20 Hz of wall time (1 Hz simulated at
20x) and both send their GCS heartbeat at 1 Hz of wall time. The tests therefore raise
COM_OF_LOSS_T and COM_DL_LOSS_T through the clients' own parameter calls first, as a PX4 SITL
user running with PX4_SIM_SPEED_FACTOR would.
"""
import asyncio
import math
import os
import queue
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time

import pytest

import fpmav
from pymavlink import mavutil

MC = mavutil.mavlink
QGC_PLANS = os.path.join(fpmav.ROOT, "..", "shared", "qgc-plans")
HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's home, fieldpilot sim's default


def qgc_plan(name):
    path = os.path.normpath(os.path.join(QGC_PLANS, name))
    if not os.path.exists(path):
        pytest.skip(f"{path} is not here: QGC's plans are read from ../shared/qgc-plans, not copied")
    return path


def offset(north_m, east_m, home=HOME):
    """(lat, lon) `north_m`, `east_m` from `home` (flat-earth, good to mm at these ranges)."""
    lat = home[0] + math.degrees(north_m / 6378137.0)
    lon = home[1] + math.degrees(east_m / (6378137.0 * math.cos(math.radians(home[0]))))
    return lat, lon


# ------------------------------------------------------------------------------------- MAVSDK

mavsdk = pytest.importorskip("mavsdk", reason="the test command installs mavsdk (tools/requirements.txt)")


async def until(gen, cond, timeout, what):
    """The first item of subscription `gen` satisfying `cond`, within `timeout` s of wall time."""
    async def first():
        async for x in gen:
            if cond(x):
                return x
    try:
        return await asyncio.wait_for(first(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"MAVSDK: no {what} within {timeout} s") from None


async def mavsdk_flight(port, texts):
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import Attitude, PositionNedYaw, VelocityNedYaw
    from mavsdk.plugins.telemetry import FlightMode, LandedState

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK discovered no autopilot"
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        mr, par = MissionRawAsync(system), ParamAsync(system)

        async def collect():
            async for t in tel.subscribe_status_text():
                texts.append(t.text)
        collector = asyncio.ensure_future(collect())

        health = await until(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok
                             and h.is_armable, 20, "healthy vehicle")
        assert health.is_local_position_ok
        # Parameters: PX4's names and defaults, set through MAVSDK's param and action plugins.
        assert await par.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
        await par.set_param_float("COM_OF_LOSS_T", 5.0)
        await par.set_param_float("COM_DL_LOSS_T", 300.0)
        await par.set_param_float("MPC_XY_CRUISE", 2.0)
        await act.set_takeoff_altitude(6.0)
        await act.set_return_to_launch_altitude(12.0)
        assert await act.get_takeoff_altitude() == pytest.approx(6.0)

        # Arm, take off (AUTO.TAKEOFF to MIS_TAKEOFF_ALT), Hold.
        await act.arm()
        await act.takeoff()
        await until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 5.2, 60, "takeoff to 6 m")
        await until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 30, "Hold after takeoff")

        # Offboard: position, velocity, attitude setpoints, then back to Hold.
        await off.set_position_ned(PositionNedYaw(0.0, 0.0, -6.0, 0.0))
        await off.start()
        await until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.OFFBOARD, 10, "OFFBOARD")
        await off.set_position_ned(PositionNedYaw(8.0, 0.0, -6.0, 0.0))
        await until(tel.subscribe_position_velocity_ned(), lambda p: abs(p.position.north_m - 8.0) < 0.5, 60,
                    "the offboard position setpoint")
        await off.set_velocity_ned(VelocityNedYaw(0.0, 1.5, 0.0, 0.0))
        await until(tel.subscribe_position_velocity_ned(), lambda p: p.position.east_m > 4.0, 60,
                    "the offboard velocity setpoint")
        hover = await par.get_param_float("MPC_THR_HOVER")
        await off.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
        start = (await tel.position()).relative_altitude_m
        await asyncio.sleep(0.2)
        assert await tel.flight_mode() == FlightMode.OFFBOARD
        assert abs((await tel.position()).relative_altitude_m - start) < 3.0, "level at hover thrust"
        await off.set_position_ned(PositionNedYaw(8.0, 4.0, -6.0, 0.0))
        await off.stop()
        await until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 10, "Hold after offboard")

        # QGC's PX4 SITL test plan, imported by MAVSDK's own .plan reader: its terrain-mode
        # items have no altitude (null, sent as NaN). PX4 takes the upload and warns.
        data = await mr.import_qgroundcontrol_mission(qgc_plan("PX4SITL-PX4-MultiRotor.plan"))
        assert len(data.mission_items) == 11
        await mr.upload_mission(data.mission_items)
        await until_text(texts, "item 6 has no altitude", 10)

        # QGC's simple_square.plan: upload, fly to the end.
        data = await mr.import_qgroundcontrol_mission(qgc_plan("simple_square.plan"))
        await mr.upload_mission(data.mission_items)
        downloaded = await mr.download_mission()
        assert [i.command for i in downloaded] == [22, 16, 16, 16, 16]
        await mr.start_mission()
        await until(mr.subscribe_mission_progress(), lambda p: p.total == 5 and p.current == 5, 180,
                    "the end of simple_square.plan")
        assert await mr.is_mission_finished()

        # Goto (DO_REPOSITION), land there, disarm.
        home = await tel.home()
        lat, lon = offset(-15.0, 10.0, (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m))
        await act.goto_location(lat, lon, home.absolute_altitude_m + 8.0, 0.0)
        await until(tel.subscribe_position(), lambda p: abs(p.latitude_deg - lat) < 5e-6
                    and abs(p.longitude_deg - lon) < 7e-6 and abs(p.relative_altitude_m - 8.0) < 0.8, 120,
                    "the goto position")
        await act.land()
        await until(tel.subscribe_armed(), lambda a: not a, 120, "disarm after landing")
        assert await tel.landed_state() == LandedState.ON_GROUND
        here = await tel.position()
        assert abs(here.latitude_deg - lat) < 1e-5 and abs(here.longitude_deg - lon) < 1.5e-5, "landed where it was"

        # Again: arm, take off, return to launch, land at home, disarm.
        await act.arm()
        await act.takeoff()
        await until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 5.2, 60, "second takeoff")
        await act.return_to_launch()
        await until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.RETURN_TO_LAUNCH, 10, "RTL")
        await until(tel.subscribe_armed(), lambda a: not a, 180, "disarm after RTL")
        here = await tel.position()
        assert abs(here.latitude_deg - home.latitude_deg) < 1e-5
        assert abs(here.longitude_deg - home.longitude_deg) < 1.5e-5, "back home"
        collector.cancel()


async def until_text(texts, needle, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if any(needle in t for t in texts):
            return
        await asyncio.sleep(0.05)
    raise AssertionError(f"no STATUSTEXT with {needle!r}; heard {texts}")


def test_mavsdk_flies_params_takeoff_offboard_qgc_mission_goto_land_rtl():
    port = fpmav.free_udp_port()
    texts = []
    with fpmav.SimProcess("--speed", "20", "--onboard-port", "0", "--gcs-port", "0", "--onboard-remote", port,
                          "--gcs-remote", fpmav.free_udp_port()) as sim:
        try:
            asyncio.run(asyncio.wait_for(mavsdk_flight(port, texts), 600))
        except BaseException:
            print("".join(sim.lines[-40:]))
            print("STATUSTEXT heard:", texts)
            raise
    summary = "".join(sim.lines)
    assert "Collision" not in summary, summary[-2000:]
    # MAVSDK reassembles chunked STATUSTEXT: the long warning arrived whole.
    assert any(t.startswith("Warning: item 6 has no altitude") and t.endswith("current one") for t in texts), texts


async def mavsdk_failure_injection(port):
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.failure import FailureAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.plugins.failure import FailureError, FailureType, FailureUnit

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK discovered no autopilot"
        par = ParamAsync(system)
        # MAVSDK reads SYS_FAILURE_EN when its failure plugin starts: enable it first, as on PX4.
        await par.set_param_int("SYS_FAILURE_EN", 1)
        assert await par.get_param_int("SYS_FAILURE_EN") == 1
        failure = FailureAsync(system)
        await failure.inject(FailureUnit.SENSOR_DISTANCE_SENSOR, FailureType.OFF, 0)
        with pytest.raises(FailureError, match="UNSUPPORTED"):
            await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        await failure.inject(FailureUnit.SENSOR_DISTANCE_SENSOR, FailureType.OK, 0)


def test_mavsdk_failure_plugin_fails_and_restores_the_distance_sensor():
    # MAVSDK's failure plugin (PX4's failure injection, MAV_CMD_INJECT_FAILURE) against the sim.
    port = fpmav.free_udp_port()
    with fpmav.SimProcess("--onboard-port", "0", "--gcs-port", "0", "--onboard-remote", port,
                          "--gcs-remote", fpmav.free_udp_port()):
        asyncio.run(asyncio.wait_for(mavsdk_failure_injection(port), 60))


# ----------------------------------------------------------------------------------- MAVProxy

MAVPROXY = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


class MavProxy:
    """MAVProxy headless on `master` (udpin), its console driven through stdin, forwarding
    everything to `out` (where a pymavlink monitor listens). `expect` waits for a console line."""

    def __init__(self, master_port, out_port, state_dir):
        cmd = [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{master_port}", f"--out=udpout:127.0.0.1:{out_port}",
               f"--state-basedir={state_dir}", "--source-system=255", "--source-component=190"]
        self.p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, bufsize=1, cwd=state_dir)
        self.q, self.log = queue.Queue(), []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.log.append(line)
            self.q.put(line)

    def send(self, line):
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def expect(self, pattern, timeout=30.0):
        deadline = time.time() + timeout
        rx = re.compile(pattern)
        while time.time() < deadline:
            try:
                line = self.q.get(timeout=min(1.0, deadline - time.time()))
            except queue.Empty:
                continue
            found = rx.search(line)
            if found:
                return found
        raise AssertionError(f"MAVProxy printed no {pattern!r} in {timeout} s; last lines:\n" + "".join(self.log[-30:]))

    def command(self, line, pattern, timeout=15.0, tries=3):
        """Types `line` and waits for `pattern`, typing it again (as a person would) when no
        answer comes: MAVProxy sends a command once, and while the GCS link still streams at
        its SITL rates (500 Hz of wall time at 10x) the kernel drops datagrams MAVProxy's
        Python loop has not read yet, a COMMAND_ACK among them (UDP RcvbufErrors, issue #17).
        Only for commands that are idempotent on the vehicle."""
        for k in range(tries):
            self.send(line)
            try:
                return self.expect(pattern, timeout / tries)
            except AssertionError:
                if k == tries - 1:
                    raise

    def close(self):
        if self.p.poll() is None:
            try:
                self.send("exit")
                self.p.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.p.kill()
                self.p.wait()


def monitor_wait(mon, types, cond, timeout, what):
    msg = fpmav.wait(mon, types, timeout=timeout, cond=cond)
    assert msg is not None, f"the monitor saw no {what} within {timeout} s"
    return msg


def monitor_param(mon, name, value, timeout):
    """Reads `name` through MAVProxy (which forwards the monitor's requests) until it is
    `value`: the answer to a request can be lost, a repeated request cannot be."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        mon.mav.param_request_read_send(1, 1, name.encode(), -1)
        p = fpmav.wait(mon, "PARAM_VALUE", timeout=1.0, cond=lambda p: p.param_id == name)
        if p is not None and abs(p.param_value - value) < 1e-3:
            return
    raise AssertionError(f"{name} did not become {value} in {timeout} s")


def armed(hb):
    return hb.get_srcComponent() == 1 and bool(hb.base_mode & MC.MAV_MODE_FLAG_SAFETY_ARMED)


def write_wpl(path, rows):
    """QGC WPL 110: row 0 the home (MAVProxy uploads it as item 0), then (command, frame, p1..p4, lat, lon, alt)."""
    with open(path, "w") as f:
        f.write("QGC WPL 110\n")
        f.write(f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]:.7f}\t{HOME[1]:.7f}\t{HOME[2]:.2f}\t1\n")
        for k, (command, frame, p1, p2, p3, p4, lat, lon, alt) in enumerate(rows, start=1):
            f.write(f"{k}\t0\t{frame}\t{command}\t{p1}\t{p2}\t{p3}\t{p4}\t{lat:.7f}\t{lon:.7f}\t{alt:.2f}\t1\n")


@pytest.mark.skipif(not os.path.exists(MAVPROXY), reason="the test command installs MAVProxy")
def test_mavproxy_params_wp_load_mission_guided_rtl_and_signing_setup():
    master, out = fpmav.free_udp_port(), fpmav.free_udp_port()
    mon = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out}", source_system=254)
    with tempfile.TemporaryDirectory() as d, \
            fpmav.SimProcess("--speed", "10", "--onboard-port", "0", "--gcs-port", "0",
                             "--onboard-remote", fpmav.free_udp_port(), "--gcs-remote", master) as sim:
        mp = MavProxy(master, out, d)
        try:
            mp.expect(r"online system 1", 30)
            # MAVProxy's `param set` needs the parameter list first (FTP is answered with a
            # NAK at once, so it falls back to PARAM_REQUEST_LIST without waiting).
            mp.expect(r"Received \d+ parameters", 30)
            # The GCS link streams attitude and positions at 50 Hz simulated, 500 Hz of wall
            # time at 10x: more than a Python console parses on a busy machine (UDP drops what
            # it cannot read). 5 Hz, as a user would ask for with SET_MESSAGE_INTERVAL.
            for mid in (30, 31, 32, 33):
                mp.command(f"long SET_MESSAGE_INTERVAL {mid} 200000", r"SET_MESSAGE_INTERVAL: ACCEPTED")
            for name, value in (("COM_DL_LOSS_T", 300), ("RTL_RETURN_ALT", 12), ("MPC_XY_CRUISE", 2)):
                mp.send(f"param set {name} {value}")
                monitor_param(mon, name, value, 15)
            # A QGC plan converted to WPL: MAVProxy uploads the home row as item 0, so the
            # takeoff is no longer the first position item, and PX4's feasibility check says so.
            square = os.path.join(d, "square.txt")
            assert subprocess.run([fpmav.fieldpilot_binary(), "mission", qgc_plan("simple_square.plan"), "--wpl", square],
                                  capture_output=True).returncode == 0
            mp.send(f"wp load {square}")
            mp.expect(r"Loaded 6 waypoints", 15)
            mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
            mp.send("arm throttle")
            mp.expect(r"ARMED", 15)
            mp.send("long MISSION_START")
            mp.expect(r"Mission rejected: takeoff not first waypoint item", 15)
            mp.expect(r"MISSION_START: TEMPORARILY_REJECTED", 15)
            # The same square without the takeoff: PX4 takes off vertically first.
            wps = [offset(20, 20), offset(20, -20), offset(-20, -20), offset(-20, 20)]
            flyable = os.path.join(d, "square_no_takeoff.txt")
            write_wpl(flyable, [(16, 3, 0, 0, 0, 0, la, lo, 10) for la, lo in wps])
            mp.send(f"wp load {flyable}")
            mp.expect(r"Loaded 5 waypoints", 15)
            mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
            mp.send("wp list")
            mp.expect(r"Saved 5 waypoints|Requesting 5 waypoints", 15)
            mp.send("arm throttle")
            monitor_wait(mon, "HEARTBEAT", armed, 15, "an armed vehicle")
            mp.command("long MISSION_START", r"MISSION_START: ACCEPTED")
            # Streamed state, not the one-off MISSION_ITEM_REACHED (a datagram a busy reader can lose).
            monitor_wait(mon, "MISSION_CURRENT", lambda c: c.get_srcComponent() == 1 and c.total == 5
                         and c.mission_state == MC.MISSION_STATE_COMPLETE, 150, "the mission complete")
            # guided: DO_REPOSITION in the relative frame; PX4 reads z as AMSL, so 8 m above
            # home is home's altitude + 8.
            lat, lon = offset(5, 5)
            mp.command(f"guided {lat:.7f} {lon:.7f} {HOME[2] + 8}", r"DO_REPOSITION: ACCEPTED")
            monitor_wait(mon, "GLOBAL_POSITION_INT", lambda g: abs(g.lat * 1e-7 - lat) < 5e-6 and abs(g.lon * 1e-7 - lon) < 7e-6
                         and abs(g.relative_alt * 1e-3 - 8) < 1.0, 120, "the guided position")
            # `rtl` and `mode RTL` fail in pymavlink's PX4 mode mapping; the command works.
            mp.command("long NAV_RETURN_TO_LAUNCH", r"NAV_RETURN_TO_LAUNCH: ACCEPTED")
            monitor_wait(mon, "HEARTBEAT", lambda h: h.get_srcComponent() == 1 and not armed(h), 150, "disarm after RTL")
            landed = monitor_wait(mon, "EXTENDED_SYS_STATE", lambda e: True, 10, "EXTENDED_SYS_STATE")
            assert landed.landed_state == MC.MAV_LANDED_STATE_ON_GROUND
            g = monitor_wait(mon, "GLOBAL_POSITION_INT", lambda g: True, 10, "a position")
            assert abs(g.lat * 1e-7 - HOME[0]) < 1e-5 and abs(g.lon * 1e-7 - HOME[1]) < 1.5e-5, "landed at home"
            # MAVLink 2 signing: MAVProxy sends the key (SETUP_SIGNING), both ends sign from
            # then on, and a parameter set still works; unsigned frames from elsewhere do not.
            mp.send("signing setup fieldpilot-test-passphrase")
            mp.expect(r"Setup signing key", 15)
            mp.send("param set MIS_TAKEOFF_ALT 3.5")
            monitor_param(mon, "MIS_TAKEOFF_ALT", 3.5, 15)
            intruder = mavutil.mavlink_connection(f"udpout:{sim.bound['gcs'][0]}", source_system=250)
            intruder.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.0, MC.MAV_PARAM_TYPE_REAL32)
            stray = fpmav.wait(mon, "PARAM_VALUE", timeout=2.0, cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT"
                               and abs(p.param_value - 1.0) < 1e-3)
            assert stray is None, "an unsigned PARAM_SET was obeyed"
            intruder.close()
        except BaseException:
            print("".join(mp.log[-60:]))
            print("".join(sim.lines[-30:]))
            raise
        finally:
            mp.close()
            mon.close()
    summary = "".join(sim.lines)
    assert "Collision" not in summary
    m = re.search(r"(\d+) unsigned", summary)
    assert m and int(m.group(1)) >= 1, "the sim counted the unsigned frame it dropped: " + summary[-600:]
