"""The bridge on real autopilots (issue #14): opt-in, skipped unless one is given.

    FP_ARDUPILOT_SITL=/path/to/arducopter  pytest -s tools/test_real_autopilot.py
    FP_PX4_SITL=/path/to/px4_sitl_default  pytest -s tools/test_real_autopilot.py

FP_ARDUPILOT_SITL is an ArduCopter SITL binary (`./waf configure --board sitl && ./waf
copter`: build/sitl/bin/arducopter), run with its built-in quad model; FP_PX4_SITL is a PX4
SITL build directory (`make px4_sitl_default`: build/px4_sitl_default), run with the SIH
quadrotor (PX4_SIM_MODEL=sihsim_quadx, no Gazebo). Neither is part of fieldpilot; both are
built by hand from their public sources and talk on loopback only.

Per autopilot, one start and six flights in order, each with a fresh bridge process (its
output and limits chosen by profile, `--output auto`, unless FP_BRIDGE_OUTPUT says) and the
proximity companion `tools/proximity.py` (component 158) publishing a virtual cylinder (the
first four) or a wall with a door (the last two):

1. a mission from the ground: take-off, 3 waypoints around the cylinder, land (the bridge
   takes the mission over when the ground station switches to AUTO, and flies it to the end);
2. goto 4 m north past the cylinder, with avoidance: held to < 0.1 m (maximum and mean) where
   the autopilot's own Hold stays within 0.1 m (ArduCopter SITL), else with a maximum at most
   1.5 times and a mean at most twice that Hold's (PX4 SIH, whose simulated GPS makes its Hold
   wander 0.3-0.8 m); the overshoot past the goal from the first pass is reported and, where
   the Hold allows it, held to 0.1 m;
3. a ground-station mode change in flight: the bridge yields and does not take back;
4. the bridge killed (SIGKILL) at three points of a leg past the cylinder (2.0, 1.4 and 0.9 m
   before its axis): the autopilot's own reaction (ArduCopter GUID_TIMEOUT, PX4 COM_OF_LOSS_T
   then Hold) stops the vehicle outside the cylinder, within the room there was ahead of it at
   the kill less 0.1 m (issue #31), level and still;
5. a mission from the ground through a wall's door with the planning layer (FP_PLAN 1, issue
   #29): a wall 2.5 m ahead across the way, 8 m long, with a door whose middle is 1.5 m aside
   (1.4 m wide; 2 m on PX4 SIH, whose estimate's σ the planner's margins grow with); the track crosses the wall's line only in the door, never enters the wall, and the
   bridge hands the vehicle over at the waypoint behind it;
6. the same mission by the method alone (FP_PLAN 0), for comparison: whether it passes is
   reported; that it never enters the wall is asserted.

FP_BRIDGE_OUTPUT (attitude, position) and FP_BRIDGE_ARGS (more bridge options) change what the
bridge is run with. Each flight prints one line of numbers (times, errors, the tilt command's step-to-step
change from the bridge's tlog), which the README's "On PX4 / On ArduPilot" sections quote.
"""
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fpmav import ROOT, fieldpilot_binary, free_udp_port, mavutil  # noqa: E402
import fptlog  # noqa: E402
import proximity  # noqa: E402

ARDUPILOT = os.environ.get("FP_ARDUPILOT_SITL")
PX4 = os.environ.get("FP_PX4_SITL")
# The cylinder on every path: 2 m north, just east of the line, radius 0.15 m (metres, NED).
CYLINDER = (2.0, 0.05, 0.15)
ALT = 2.5
# What the bridge sends: chosen by the bridge for the autopilot it finds (`--output auto`:
# position on both, said at start-up); FP_BRIDGE_OUTPUT (attitude, position) overrides.
OUTPUT = os.environ.get("FP_BRIDGE_OUTPUT")
# More bridge options for every flight, e.g. FP_BRIDGE_ARGS="--param FP_REF_TRIM_T=0".
EXTRA_ARGS = os.environ.get("FP_BRIDGE_ARGS", "").split()


def wait(conn, types, timeout, pred=lambda m: True):
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=types, blocking=True, timeout=0.2)
        if m is not None and m.get_srcComponent() == 1 and pred(m):
            return m
    return None


class Autopilot:
    """What the flights need of an autopilot: its processes, a ground-station link, its modes."""

    name = ""
    guided = hold = auto = 0
    sensor_rate_hz = 50
    home_item = True
    # Slower than this is hovering (m/s, horizontal).
    still_mps = 0.1
    # The door flights' door (m): the warehouse's doorway.
    door_m = 1.4

    def __init__(self, tmp):
        self.tmp = tmp
        self.procs = []
        self.texts = []
        self.pos = None
        self.vel = None
        self.att = None
        self.mode = None
        self.armed = False
        self.landed_state = None
        self.target = None
        self.ready = False

    def pump(self, dt):
        """Reads the ground-station link for `dt` seconds, keeping the latest state."""
        end = time.time() + dt
        while True:
            left = end - time.time()
            m = self.gcs.recv_match(blocking=True, timeout=max(0.0, min(0.1, left)))
            if m is not None and m.get_srcSystem() == 1:
                k = m.get_type()
                if k == "LOCAL_POSITION_NED":
                    self.pos, self.vel = (m.x, m.y, m.z), (m.vx, m.vy, m.vz)
                elif k == "ATTITUDE":
                    self.att = (m.roll, m.pitch)
                elif k == "HEARTBEAT" and m.get_srcComponent() == 1:
                    self.mode = m.custom_mode
                    self.armed = bool(m.base_mode & 128)
                elif k == "POSITION_TARGET_LOCAL_NED":
                    t = (m.x, m.y, m.z)
                    self.target = t if all(math.isfinite(x) for x in t) else None
                elif k == "EXTENDED_SYS_STATE":
                    self.landed_state = m.landed_state
                elif k == "STATUSTEXT":
                    self.texts.append(m.text)
            if left <= 0:
                return

    def until(self, cond, timeout, what):
        end = time.time() + timeout
        while time.time() < end:
            self.pump(0.1)
            if cond():
                return
        raise AssertionError(f"{self.name}: {what} not within {timeout} s (pos {self.pos}, mode {self.mode}, "
                             f"texts {self.texts[-8:]})")

    def command(self, cmd, *p, timeout=3.0):
        p = list(p) + [0] * (7 - len(p))
        for _ in range(3):
            self.gcs.mav.command_long_send(1, 1, cmd, 0, *p)
            # Only an ACK addressed to this ground station (the bridge's are forwarded here too).
            ack = wait(self.gcs, ["COMMAND_ACK"], timeout,
                       lambda m: m.command == cmd and m.target_system in (0, 255))
            if ack is not None:
                return ack.result
        return None

    def stream(self, msg_id, hz):
        self.command(511, msg_id, 1e6 / hz)

    def upload(self, items):
        """MISSION_ITEM_INTs, home first (ArduPilot's item 0; PX4 has no home item)."""
        g = self.gcs
        items = items if self.home_item else items[1:]
        g.mav.mission_count_send(1, 1, len(items), 0)
        for _ in range(len(items)):
            r = wait(g, ["MISSION_REQUEST_INT", "MISSION_REQUEST"], 5)
            assert r is not None, f"{self.name} did not request the mission"
            it = items[r.seq]
            radius = it[5] if len(it) > 5 else 0  # param2, the acceptance radius (m)
            g.mav.mission_item_int_send(1, 1, r.seq, it[0], it[1], 0, 1, 0, radius, 0, 0, it[2], it[3], it[4], 0)
        ack = wait(g, ["MISSION_ACK"], 5)
        assert ack is not None and ack.type == 0, f"mission not accepted: {ack}"

    def wait_ready(self, timeout=150):
        """Until the autopilot arms (its estimator and GPS are ready), then disarmed again;
        once per start. (After a bridge has come and gone, PX4 SIH refused to arm from the
        ground station, "Resolve system health failures first", with "Connection to mission
        computer lost" in its log: later flights leave the arming to the bridge, as a
        companion's mission does.)"""
        if self.ready:
            return
        end = time.time() + timeout
        while time.time() < end and not self.armed:
            if not isinstance(self, ArduCopter) or self.set_mode(self.guided) == 0:
                self.command(400, 1)
            self.pump(2.0)
        assert self.armed, f"{self.name} never armed: {self.texts[-5:]}"
        self.command(400, 0)
        self.until(lambda: not self.armed, 10, "disarmed")
        self.ready = True

    def tilt_deg(self):
        return math.degrees(math.acos(max(-1.0, min(1.0, math.cos(self.att[0]) * math.cos(self.att[1])))))

    def speed(self):
        return math.hypot(self.vel[0], self.vel[1])

    def stop(self):
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


class ArduCopter(Autopilot):
    name = "ArduCopter"
    # BRAKE, not LOITER, for the ground station's "hold": SITL's throttle stick rests low, and
    # LOITER reads it as a descent.
    guided, hold, auto, land = 4, 17, 3, 9

    def start(self):
        self.bridge_port, gcs_port, self.sensor_port = free_udp_port(), free_udp_port(), free_udp_port()
        parm = os.path.join(self.tmp, "fp.parm")
        # A quad X, flown on SITL's X airframe (`--model x`; `quad` is SITL's + frame,
        # libraries/SITL/SIM_Frame.cpp); GUID_OPTIONS bit 3 (SET_ATTITUDE_TARGET's thrust is
        # thrust) only for FP_BRIDGE_OUTPUT=attitude, the position output needs none; WPNAV_RADIUS
        # 25 cm: ArduCopter drops a waypoint's param2 (AP_Mission.cpp keeps only the delay for
        # copters) and the bridge, by profile, reaches a waypoint at the autopilot's own radius;
        # the accelerometer calibration SITL would otherwise ask for before arming.
        lines = ["FRAME_CLASS 1", "FRAME_TYPE 1", "GUID_OPTIONS 8", "FS_GCS_ENABLE 0", "WPNAV_RADIUS 25"]
        for ax in "XYZ":
            lines += [f"INS_ACCOFFS_{ax} 0.001", f"INS_ACC2OFFS_{ax} 0.001",
                      f"INS_ACCSCAL_{ax} 1.001", f"INS_ACC2SCAL_{ax} 1.001"]
        with open(parm, "w") as f:
            f.write("\n".join(lines) + "\n")
        instance = int(os.environ.get("FP_ARDUPILOT_INSTANCE", "5"))
        self.procs.append(subprocess.Popen(
            [ARDUPILOT, "-w", "--model", "x", "--defaults", parm, "-I", str(instance),
             "--serial0", f"udpclient:127.0.0.1:{self.bridge_port}",
             "--serial1", f"udpclient:127.0.0.1:{gcs_port}",
             "--serial2", f"udpclient:127.0.0.1:{self.sensor_port}",
             "--home", "-35.363261,149.165230,584,0"],
            cwd=self.tmp, stdout=open(os.path.join(self.tmp, "arducopter.log"), "w"), stderr=subprocess.STDOUT))
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
        assert wait(self.gcs, ["HEARTBEAT"], 60) is not None, "no heartbeat from ArduCopter"
        for msg_id, hz in ((32, 20), (30, 20), (245, 5)):
            self.stream(msg_id, hz)
        self.pump(1.0)

    def set_mode(self, mode):
        return self.command(176, 1, mode)

    def arm_and_takeoff(self, alt=ALT):
        # ArduCopter takes GUIDED and arms only once its EKF has a position: keep asking.
        end = time.time() + 150
        while time.time() < end and not (self.armed and self.mode == self.guided):
            if self.set_mode(self.guided) == 0:
                self.command(400, 1)
            self.pump(2.0)
        assert self.armed, f"ArduCopter never armed: {self.texts[-5:]}"
        # Right after arming the motors spool up and NAV_TAKEOFF may be refused: ask again.
        results = []
        for _ in range(5):
            results.append(self.command(22, 0, 0, 0, 0, 0, 0, alt))
            if results[-1] == 0:
                break
            self.pump(1.0)
        assert results[-1] == 0, f"NAV_TAKEOFF refused: {results} {self.texts[-5:]}"
        self.until(lambda: self.pos and -self.pos[2] > alt - 0.2, 30, "take-off")



class Px4Sih(Autopilot):
    name = "PX4 SIH"
    sensor_rate_hz = 20  # the payload link's 4000 B/s
    home_item = False
    # SIH's GPS velocity noise is 0.06-0.16 m/s per axis (`sensor_gps_sim`): its Hold's
    # estimate crosses 0.1 m/s for 20 s at a time.
    still_mps = 0.25
    # EKF2 reports a 0.21 m position σ on SIH (ODOMETRY's covariance), and the planner keeps
    # FP_PLAN_INFLATE 0.3 m + 2 σ = 0.72 m from every wall: more than a 1.4 m door's half-width
    # (flown: the planner took the way round the wall's end, 5.3 m east). A 2 m door leaves
    # 0.28 m beyond those margins either side.
    door_m = 2.0
    # PX4 custom_mode: main mode << 16 | sub mode << 24.
    guided = 6 << 16
    hold = (4 << 16) | (3 << 24)
    auto = (4 << 16) | (4 << 24)
    land = (4 << 16) | (6 << 24)

    def start(self):
        # PX4 instance 0's fixed ports: onboard link 14580 -> 14540 (the bridge), GCS 18570 ->
        # 14550, and the payload link 14280 -> 14030 (the proximity companion's state).
        self.bridge_port, gcs_port, self.sensor_port = 14540, 14550, 14030
        root = os.path.join(self.tmp, "rootfs")
        os.makedirs(root, exist_ok=True)
        env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", HEADLESS="1")
        self.procs.append(subprocess.Popen(
            [os.path.join(PX4, "bin", "px4"), "-i", "0", "-d", os.path.join(PX4, "etc"), "-w", root,
             "-s", os.path.join(PX4, "etc", "init.d-posix", "rcS")],
            cwd=root, env=env, stdin=subprocess.DEVNULL,
            stdout=open(os.path.join(self.tmp, "px4.log"), "w"), stderr=subprocess.STDOUT))
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
        assert wait(self.gcs, ["HEARTBEAT"], 60) is not None, "no heartbeat from PX4"
        for msg_id, hz in ((32, 20), (30, 20), (245, 5)):
            self.stream(msg_id, hz)
        self.param("MIS_TAKEOFF_ALT", ALT)
        # Offboard lost with "RC available" (SITL's default) falls back to Position mode
        # (COM_OBL_RC_ACT 0), which SITL's resting virtual sticks read as a descent: Hold, as
        # the README tells PX4 users to set.
        self.param("COM_OBL_RC_ACT", 5)
        # SIH's simulated battery drains to SIM_BAT_MIN_PCT (50 %) in SIM_BAT_DRAIN (60 s); after
        # the first four flights PX4 refused to arm again ("Resolve system health failures
        # first", with battery warnings): kept full, as PX4 documents the parameter for.
        self.param("SIM_BAT_MIN_PCT", 100.0)
        self.pump(1.0)

    def param(self, name, value):
        ptype = 6 if isinstance(value, int) else 9  # MAV_PARAM_TYPE_INT32 / REAL32 (PX4 bytewise)
        wire = struct.unpack("<f", struct.pack("<i", value))[0] if ptype == 6 else value
        self.gcs.mav.param_set_send(1, 1, name.encode(), wire, ptype)
        wait(self.gcs, ["PARAM_VALUE"], 3, lambda m: m.param_id == name)

    def set_mode(self, mode):
        return self.command(176, 1, (mode >> 16) & 0xFF, (mode >> 24) & 0xFF)

    def arm_and_takeoff(self, alt=ALT):
        end = time.time() + 120
        while time.time() < end and not self.armed:
            self.set_mode(self.hold)  # PX4 refuses to arm in AUTO.LAND, where a landing leaves it
            self.command(400, 1)
            self.pump(2.0)
        assert self.armed, f"PX4 never armed: {self.texts[-5:]}"
        self.command(22, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
        self.until(lambda: self.pos and -self.pos[2] > alt - 0.2, 30, "take-off")
        self.set_mode(self.hold)
        self.pump(2.0)


def autopilots():
    out = []
    if ARDUPILOT:
        out.append(pytest.param(ArduCopter, id="arducopter"))
    if PX4:
        out.append(pytest.param(Px4Sih, id="px4-sih"))
    return out or [pytest.param(None, id="none", marks=pytest.mark.skip(
        reason="set FP_ARDUPILOT_SITL=/path/to/arducopter or FP_PX4_SITL=/path/to/px4_sitl_default"))]


_HELP = {}


def bridge_supports(flag):
    """Whether the bridge binary takes `flag` (an older build, FIELDPILOT_BIN, for numbers from
    before a change, does not take every option this test passes)."""
    if "text" not in _HELP:
        _HELP["text"] = subprocess.run([fieldpilot_binary(), "bridge", "--help"], capture_output=True,
                                       text=True).stdout
    return flag in _HELP["text"]


class Companion:
    """The bridge and the proximity publisher, as processes."""

    def __init__(self, ap, tmp, name, *bridge_args, obstacles=None):
        """`obstacles`: proximity.py's obstacle options (default: the cylinder)."""
        self.tlog = os.path.join(tmp, f"{name}.tlog")
        obstacles = obstacles or ["--cylinder", ",".join(str(x) for x in CYLINDER)]
        self.prox = subprocess.Popen(
            [sys.executable, os.path.join(ROOT, "tools", "proximity.py"), "--autopilot",
             f"udpin:127.0.0.1:{ap.sensor_port}", "--to", f"udpout:127.0.0.1:{ap.bridge_port}",
             *obstacles, "--rate", str(ap.sensor_rate_hz)],
            stdout=subprocess.DEVNULL, stderr=open(os.path.join(tmp, f"{name}.proximity.log"), "w"))
        self.log = os.path.join(tmp, f"{name}.bridge.log")
        output = ("--output", OUTPUT) if OUTPUT else ()
        self.bridge = subprocess.Popen(
            [fieldpilot_binary(), "bridge", "--autopilot", f"udpin://127.0.0.1:{ap.bridge_port}", "--sysid", "1",
             "--proximity-compid", "158", "--tlog", self.tlog,
             *(("--state-dir", tmp) if bridge_supports("--state-dir") else ()), *output, *bridge_args, *EXTRA_ARGS],
            stdout=open(self.log, "w"), stderr=subprocess.STDOUT)

    def log_text(self):
        with open(self.log) as f:
            return f.read()

    def stop(self, sig=signal.SIGINT):
        if self.bridge.poll() is None:
            self.bridge.send_signal(sig)
        try:
            self.bridge.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.bridge.kill()
        self.prox.terminate()
        self.prox.wait(timeout=10)


@pytest.fixture(scope="module", params=autopilots())
def ap(request):
    tmp = tempfile.mkdtemp(prefix="fp-real-")
    a = request.param(tmp)
    try:
        a.start()
        yield a
    finally:
        a.stop()
        print(f"\n{a.name}: logs in {tmp}")


def horizontal_to_cylinder(p):
    return math.hypot(p[0] - CYLINDER[0], p[1] - CYLINDER[1]) - CYLINDER[2]


def report(name, **kv):
    print(f"\n[{name}] " + " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in kv.items()))


def mission_frame(ap):
    """HOME_POSITION, and ll(n, e): (lat, lon) in 1e-7 degrees of the point n metres north and
    e east of home."""
    ap.gcs.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE HOME_POSITION
    h = wait(ap.gcs, ["HOME_POSITION"], 10)
    assert h is not None, "no HOME_POSITION"
    lat0, lon0 = h.latitude * 1e-7, h.longitude * 1e-7

    def ll(n, e):
        return (int(round((lat0 + n / 111_320.0) * 1e7)),
                int(round((lon0 + e / (111_320.0 * math.cos(math.radians(lat0)))) * 1e7)))

    return h, ll


def fly_the_mission(ap, c, items, within_s=240, watch=lambda p: None):
    """Uploads `items`, switches to AUTO and waits until the vehicle has flown and is landed
    and disarmed, calling `watch` with each position above 1 m. Returns (seconds, where the
    bridge last had the vehicle: the last armed position in its guided mode)."""
    ap.upload(items)
    ap.pump(1.0)
    t0 = time.time()
    # The bridge takes the mission over when the ground station switches to AUTO, and takes
    # off itself (ArduCopter: GUIDED, arm, NAV_TAKEOFF; PX4: arm, AUTO.TAKEOFF).
    ap.set_mode(ap.auto)
    end = time.time() + within_s
    flew = False
    # Heartbeats come at 1 Hz, so the hand-back is seen up to a second late: the landing after
    # it is the autopilot's own. Armed: PX4 shows OFFBOARD again once it has disarmed after its
    # own Land.
    handed_at = None
    while time.time() < end:
        ap.pump(0.2)
        if ap.pos and -ap.pos[2] > 1.0:
            flew = True
            watch(ap.pos)
        if flew and ap.armed and ap.mode == ap.guided:
            handed_at = ap.pos
        if flew and not ap.armed:
            break
    assert flew and not ap.armed, f"the mission did not end landed and disarmed: {ap.texts[-10:]} {c.log_text()[-2000:]}"
    assert handed_at is not None, "the bridge never had the vehicle"
    return time.time() - t0, handed_at


def test_1_mission_from_the_ground_around_the_cylinder_to_the_landing(ap):
    ap.wait_ready()
    h, ll = mission_frame(ap)
    rel = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT... as MISSION_ITEM_INT frame 3 (relative alt)
    home = (0, 16, *ll(0, 0), h.altitude * 1e-3)
    wp = 0.25
    items = [home, (rel, 22, *ll(0, 0), ALT), (rel, 16, *ll(1.2, -0.6), ALT, wp), (rel, 16, *ll(2.8, -0.6), ALT, wp),
             (rel, 16, *ll(4.0, 0.0), ALT, wp), (rel, 21, *ll(4.0, 0.0), 0.0)]
    ap.pump(10.0)  # the estimator settles (a take-off right after its origin is set can reset yaw)
    # The waypoints have a 0.25 m acceptance radius, as a mission for a real vehicle has one
    # (ArduCopter's WPNAV_RADIUS and PX4's NAV_ACC_RAD default to 2 m; param2 = 0 is the
    # paper's 0.1 m in the bridge): the first waypoint is 0.9 m from the cylinder, and the
    # paper's controller comes to rest 0.13 m short of it, at its APF's equilibrium (measured on
    # ArduCopter with the position output, which holds the vehicle still; the attitude output's
    # wobble had crossed 0.1 m by chance). The land item keeps the bridge's 0.1 m.
    c = Companion(ap, ap.tmp, "mission", "--take-over-missions")
    try:
        closest = [float("inf")]
        took, handed_at = fly_the_mission(
            ap, c, items, watch=lambda p: closest.__setitem__(0, min(closest[0], horizontal_to_cylinder(p))))
        closest = closest[0]
        # HOME_POSITION's x, y: where home is in the local frame (PX4's origin is not home).
        # The autopilot lands by itself after the hand-back, so the bridge is judged by where it
        # handed the vehicle over (within the reach radius, plus the estimate's wander); the
        # touchdown is reported (PX4 SIH's own Land drifted up to 1.1 m on the way down from
        # 2.5 m, ArduCopter's 0.1-0.2 m).
        handed_off = math.hypot(handed_at[0] - h.x - 4.0, handed_at[1] - h.y)
        landed_off = math.hypot(ap.pos[0] - h.x - 4.0, ap.pos[1] - h.y)
        assert handed_off < 0.75, f"handed over at {handed_at}, home at {h.x, h.y}"
        assert closest > 0.0, f"flew through the cylinder: {closest:.2f} m"
        r = fptlog.report(c.tlog)
        report(f"{ap.name} mission", seconds=took, clearance_m=closest, handed_over_off_m=handed_off, landed_off_m=landed_off,
               step_p95_deg=r["step_p95_deg"], step_max_deg=r["step_max_deg"], speed_max=r["speed_max_mps"])
    finally:
        c.stop()


def holding_before_the_bridge(ap):
    """The vehicle in the autopilot's own hold, seen in a heartbeat, before a bridge starts: a
    test that failed leaves its bridge's last mode in the ground station's view until the next
    heartbeat, and the next test would read it as its own bridge flying."""
    if not ap.armed or -ap.pos[2] < 1.0:
        ap.arm_and_takeoff()
    ap.set_mode(ap.hold)
    ap.mode = None
    ap.until(lambda: ap.mode == ap.hold, 5, "the autopilot's hold before the bridge starts")


def test_2_goto_past_the_cylinder_is_held_to_10_cm(ap):
    holding_before_the_bridge(ap)
    ap.until(lambda: ap.speed() < ap.still_mps, 20, "hovering")
    # The autopilot's own position hold over as many samples as the bridge's is measured
    # below: the bound the airframe's estimator and sensors allow (PX4 SIH's GPS carries
    # 0.2 m of white noise, `sensor_gps_sim`; its own Hold wanders 0.3-0.6 m here).
    # Each sample's error is to the Hold's own setpoint where the autopilot reports one
    # (POSITION_TARGET_LOCAL_NED: PX4), as the bridge's is to its goal; otherwise to the
    # samples' mean (ArduCopter's BRAKE reports none).
    ap.stream(85, 10)
    ap.target = None
    ap.pump(0.5)
    own = []
    while len(own) < 101:
        ap.pump(0.1)
        own.append((ap.pos, ap.target))
    mean = [sum(p[i] for p, _ in own) / len(own) for i in range(3)]
    own_to = "setpoint" if all(t for _, t in own) else "mean"
    own = [(p, t or mean) for p, t in own]
    own_eh = [math.hypot(p[0] - c[0], p[1] - c[1]) for p, c in own]
    own_max, own_mean = max(own_eh), sum(own_eh) / len(own_eh)
    own_ez = [abs(p[2] - c[2]) for p, c in own]
    own_z_max, own_z_mean = max(own_ez), sum(own_ez) / len(own_ez)
    # Issue #14's target is 0.1 m. Where the autopilot's own Hold cannot do that (PX4 SIH:
    # 0.30-0.66 m max, 0.17-0.25 m mean over 15 s, measured side by side with both outputs)
    # the bridge must reach the goal as closely as that Hold wanders and hold it with a mean
    # error at most twice the Hold's (its wander is heavy-tailed: maxima of two 10 s windows
    # differ by 2x).
    # Horizontally: the vertical of a vehicle just stopped in BRAKE still settles (0.4-0.5 m
    # over the window on ArduCopter SITL), which says nothing of what its Hold can do.
    reachable = own_max < 0.1
    bound = 0.1 if reachable else 1.5 * own_max
    # The goal mirrored through the cylinder's axis: the cylinder is half-way on the path.
    start = ap.pos
    goal = (2 * CYLINDER[0] - start[0], 2 * CYLINDER[1] - start[1], -ALT)
    c = Companion(ap, ap.tmp, "goto", "--goto", ",".join(f"{x:.3f}" for x in goal))
    # The overshoot: how far past the goal, along the way, the vehicle went from its first pass.
    way = (goal[0] - start[0], goal[1] - start[1])
    length = math.hypot(*way)
    along = lambda p: ((p[0] - start[0]) * way[0] + (p[1] - start[1]) * way[1]) / length  # noqa: E731
    try:
        t0 = time.time()
        closest = float("inf")
        reached = None
        errs = []
        overshoot = 0.0
        while time.time() - t0 < 40:
            ap.pump(0.1)
            closest = min(closest, horizontal_to_cylinder(ap.pos))
            overshoot = max(overshoot, along(ap.pos) - length)
            e = math.dist(ap.pos, goal)
            if reached is None and e < bound:
                reached = time.time() - t0
            if reached is not None and time.time() - t0 > reached + 5:
                errs.append((math.hypot(ap.pos[0] - goal[0], ap.pos[1] - goal[1]), abs(ap.pos[2] - goal[2])))
            if len(errs) > 100:
                break
        assert reached is not None, f"never within {bound:.3f} m of {goal}: at {ap.pos}"
        eh, ez = [e[0] for e in errs], [e[1] for e in errs]
        r = fptlog.report(c.tlog, goal)
        report(f"{ap.name} goto", path_m=math.dist(start, goal), reach_s=reached, overshoot_m=overshoot, hold_max_m=max(eh),
               hold_mean_m=sum(eh) / len(eh), hold_vertical_max_m=max(ez), own_hold_max_m=own_max, own_hold_mean_m=own_mean,
               hold_vertical_mean_m=sum(ez) / len(ez), own_hold_vertical_max_m=own_z_max,
               own_hold_vertical_mean_m=own_z_mean, own_hold_to=own_to,
               clearance_m=closest, cruise_mps=r["speed_max_mps"], step_median_deg=r["step_median_deg"],
               step_p95_deg=r["step_p95_deg"], step_max_deg=r["step_max_deg"], tilt_max_deg=r["tilt_max_deg"])
        # Vertically the same rule: 0.1 m where the autopilot's own Hold keeps within it, else
        # a mean at most twice the Hold's (PX4 SIH's GPS altitude carries 0.5 m of white noise;
        # its Hold's vertical maximum over 10 s windows measured 0.11-0.36 m).
        if max(ez) >= 0.1:
            assert own_z_max >= 0.1, f"the goal's altitude not held to < 0.1 m: {max(ez):.3f} m"
            mean_z = sum(ez) / len(ez)
            assert mean_z < 2 * max(own_z_mean, 0.01), f"vertical hold mean {mean_z:.3f} m, the autopilot's own {own_z_mean:.3f} m"
        if max(eh) >= 0.1:
            assert not reachable, f"the goal not held to < 0.1 m: {max(eh):.3f} m"
            print(f"\n{ap.name}: the autopilot's own Hold wanders {own_max:.3f} m: the 0.1 m target is out of reach")
            mean = sum(eh) / len(eh)
            assert mean < 2 * own_mean, f"hold mean {mean:.3f} m, the autopilot's own {own_mean:.3f} m"
            assert max(eh) < 1.5 * own_max, f"hold max {max(eh):.3f} m, the autopilot's own {own_max:.3f} m"
        if reachable:
            # Issue #31: the position output's overshoot after a stop from cruise fell before the
            # hold window; judged from the first pass.
            assert overshoot <= 0.1, f"overshoot {overshoot:.3f} m past the goal"
        assert closest > 0.0, f"flew through the cylinder: {closest:.2f} m"
    finally:
        c.stop()
    ap.until(lambda: ap.mode == ap.hold or ap.mode == 17, 5, "the bridge's clean stop (Hold / BRAKE)")


def test_3_a_ground_station_mode_change_makes_the_bridge_yield(ap):
    holding_before_the_bridge(ap)
    start = ap.pos
    goal = (start[0] - 4.0, start[1], -ALT)
    c = Companion(ap, ap.tmp, "yield", "--goto", ",".join(f"{x:.3f}" for x in goal))
    try:
        ap.until(lambda: ap.mode == ap.guided and ap.speed() > 0.3, 20, "the bridge flying")
        result = ap.set_mode(ap.hold)
        assert result == 0, f"the ground station's DO_SET_MODE answered {result}"
        switched = time.time()
        ap.until(lambda: ap.mode == ap.hold, 3, "the ground station's mode")
        ap.pump(4.0)
        assert ap.mode == ap.hold, f"the bridge took the vehicle back: mode {ap.mode}"
    finally:
        c.stop()
    setpoints, _ = fptlog.read(c.tlog)
    late = [s for s in setpoints if s[0] > switched + 1.0]
    report(f"{ap.name} yield", setpoints_after_1s=len(late))
    assert not late, f"{len(late)} setpoints sent more than 1 s after the mode change"


# Where the kill flights are killed: this far before the cylinder's axis, along the leg (m).
KILL_BEFORE_M = (2.0, 1.4, 0.9)


def room_ahead(p, v):
    """Horizontal distance from p along v to the cylinder's surface (inf if the ray misses)."""
    speed = math.hypot(v[0], v[1])
    if speed < 1e-6:
        return float("inf")
    u = (v[0] / speed, v[1] / speed)
    c = (CYLINDER[0] - p[0], CYLINDER[1] - p[1])
    b = c[0] * u[0] + c[1] * u[1]
    disc = b * b - (c[0] ** 2 + c[1] ** 2 - CYLINDER[2] ** 2)
    if disc < 0 or b <= 0:
        return float("inf")
    return b - math.sqrt(disc)


def fly_to(ap, point, name):
    """A bridge flies the vehicle to `point` (NED) and stops cleanly there."""
    c = Companion(ap, ap.tmp, name, "--goto", ",".join(f"{x:.3f}" for x in point))
    try:
        ap.until(lambda: math.dist(ap.pos, point) < 0.5 and ap.speed() < ap.still_mps, 60, f"at {point}")
    finally:
        c.stop()
    ap.until(lambda: ap.mode != ap.guided, 5, "the bridge's clean stop")


def test_4_a_killed_bridge_stops_short_of_the_cylinder(ap):
    holding_before_the_bridge(ap)
    # The autopilot's own Hold, 5 s of it: how still "still" is here (PX4 SIH's Hold moves the
    # vehicle's estimate at 0.3-0.4 m/s with its GPS noise; ArduCopter's is at 0.02 m/s).
    speeds = []
    while len(speeds) < 50:
        ap.pump(0.1)
        speeds.append(ap.speed())
    own_still = sorted(speeds)[int(0.9 * (len(speeds) - 1))]
    # The leg: 3 m before the cylinder's axis to 3 m past it, on the line through it.
    before = (CYLINDER[0] - 3.0, 0.0, -ALT)
    past = (CYLINDER[0] + 3.0, 0.0, -ALT)
    rows = []
    for k, d_kill in enumerate(KILL_BEFORE_M):
        fly_to(ap, before, f"kill{k}.back")
        c = Companion(ap, ap.tmp, f"kill{k}", "--goto", ",".join(f"{x:.3f}" for x in past))
        try:
            ap.until(lambda: ap.mode == ap.guided and ap.pos[0] >= CYLINDER[0] - d_kill, 40,
                     f"the leg {d_kill} m before the cylinder")
            p0, v0, z0 = ap.pos, ap.vel, ap.pos[2]
            c.bridge.kill()
            killed = time.time()
            room = room_ahead(p0, v0)
            trace = []
            timeout = 3.0 if isinstance(ap, ArduCopter) else 1.0
            ap.stream(85, 10)  # POSITION_TARGET_LOCAL_NED: where the autopilot's reaction goes
            while time.time() - killed < timeout + 6.0:
                ap.pump(0.1)
                trace.append((time.time() - killed, ap.pos, ap.speed(), ap.tilt_deg(), ap.mode, ap.target))
        finally:
            c.stop()
        print(f"\nafter the kill at {p0[0]:.2f}, {p0[1]:.2f} (s: north east speed mode | target): " + "; ".join(
            f"{t:.1f}: {p[0]:.2f} {p[1]:.2f} {v:.2f} {m} | {tg[0]:.2f} {tg[1]:.2f}" if tg else f"{t:.1f}: {p[0]:.2f} {p[1]:.2f} {v:.2f} {m}"
            for t, p, v, _, m, tg in trace[::5]))
        travel = max(math.hypot(p[0] - p0[0], p[1] - p0[1]) for _, p, _, _, _, _ in trace)
        clearance = min(horizontal_to_cylinder(p) for _, p, _, _, _, _ in trace)
        level_at = next((t for t, _, _, tl, _, _ in trace if tl < 5.0 and all(x[3] < 5.0 for x in trace if x[0] >= t)),
                        None)
        # Where the autopilot's own reaction meant to stop (its last POSITION_TARGET_LOCAL_NED):
        # what the bridge's speed bound decides; the estimate may wander from it as the
        # autopilot's own hold does.
        targets = [tg for _, _, _, _, _, tg in trace if tg]
        stop_at = targets[-1] if targets else None
        stop_travel = math.hypot(stop_at[0] - p0[0], stop_at[1] - p0[1]) if stop_at else float("nan")
        row = dict(before_m=d_kill, speed_mps=math.hypot(v0[0], v0[1]), room_m=room, travel_m=travel,
                   stop_point_travel_m=stop_travel,
                   stop_point_clearance_m=horizontal_to_cylinder(stop_at) if stop_at else float("nan"),
                   clearance_after_m=clearance, level_after_s=level_at if level_at is not None else float("nan"),
                   alt_change_m=max(abs(p[2] - z0) for _, p, _, _, _, _ in trace),
                   # The median over the last 2 s: PX4 SIH's velocity estimate alone swings 0.3 m/s.
                   end_speed_mps=sorted(v for t, _, v, _, _, _ in trace if t >= trace[-1][0] - 2.0)[
                       len([t for t, *_ in trace if t >= trace[-1][0] - 2.0]) // 2],
                   mode=trace[-1][4])
        report(f"{ap.name} killed", **row, own_hold_speed_p90_mps=own_still)
        rows.append(row)
    for r in rows:
        # Issue #31: no estimate inside the obstacle, and no more travel than the room ahead at
        # the kill less 0.1 m; then level, holding its altitude, and still.
        assert r["clearance_after_m"] > 0.0, f"inside the cylinder after the kill: {r}"
        if math.isfinite(r["room_m"]):
            assert r["travel_m"] <= r["room_m"] - 0.1, f"ran further than the room ahead less 0.1 m: {r}"
        assert r["level_after_s"] <= (3.0 if isinstance(ap, ArduCopter) else 1.0) + 1.5, f"not level: {r}"
        assert r["end_speed_mps"] < max(ap.still_mps, 1.5 * own_still), f"still moving (own Hold p90 {own_still:.2f} m/s): {r}"


# The door flight's wall, placed from where the vehicle landed (m, local NED offsets): across
# the way WALL_N north, 0.2 m thick, WALL_HALF either side, with a door (the autopilot's
# `door_m` wide) whose middle is 1.5 m east of the straight line to the goal (issue #29: "a
# wall across the way with a door 1.5 m to the side", where the method alone escapes to the
# wrong side); the goal GOAL_N north.
WALL_N, WALL_T, WALL_HALF, DOOR_AT, GOAL_N = 2.5, 0.2, 4.0, 1.5, 5.0


def door_of(ap):
    """The door's east edges (m from the straight line)."""
    return (DOOR_AT - ap.door_m / 2, DOOR_AT + ap.door_m / 2)


def door_mission(ap, plan):
    """A mission from the ground: take off, one waypoint behind the wall, land there, flown by
    the bridge with FP_PLAN `plan` and proximity.py's two boxes. Returns what the flight did."""
    if ap.armed:
        ap.set_mode(ap.land)
        ap.until(lambda: not ap.armed, 60, "landed and disarmed before the door mission")
    ap.wait_ready()
    p0 = ap.pos
    door = door_of(ap)
    boxes = [(p0[0] + WALL_N - WALL_T / 2, p0[1] - WALL_HALF, p0[0] + WALL_N + WALL_T / 2, p0[1] + door[0]),
             (p0[0] + WALL_N - WALL_T / 2, p0[1] + door[1], p0[0] + WALL_N + WALL_T / 2, p0[1] + WALL_HALF)]
    h, ll = mission_frame(ap)

    def at(n, e):  # a point of the local frame, as (lat, lon) of the mission
        return ll(p0[0] + n - h.x, p0[1] + e - h.y)

    rel, wp = 3, 0.25
    items = [(0, 16, *ll(0, 0), h.altitude * 1e-3), (rel, 22, *at(0, 0), ALT), (rel, 16, *at(GOAL_N, 0), ALT, wp),
             (rel, 21, *at(GOAL_N, 0), 0.0)]
    ap.pump(5.0)
    name = "door" if plan else "door_alone"
    c = Companion(ap, ap.tmp, name, "--take-over-missions", "--param", f"FP_PLAN={plan}",
                  obstacles=[a for b in boxes for a in ("--box", ",".join(f"{x:.3f}" for x in b))])
    track = []
    try:
        took, handed_at = fly_the_mission(ap, c, items, within_s=300 if plan else 150, watch=track.append)
        ended = True
    except AssertionError as e:
        if plan:
            raise
        took, handed_at, ended = float("nan"), None, str(e)[:200]
    finally:
        c.stop()
    clearance = min((math.hypot(*proximity.closest_of(p, b)[:2]) if proximity.closest_of(p, b) else 0.0
                     for p in track for b in boxes), default=math.inf)
    # Where the track crossed the wall's middle line: east of the straight line by this much.
    crossings = [a[1] + (b[1] - a[1]) * (p0[0] + WALL_N - a[0]) / (b[0] - a[0]) - p0[1]
                 for a, b in zip(track, track[1:]) if (a[0] - p0[0] - WALL_N) * (b[0] - p0[0] - WALL_N) < 0]
    handed_off = math.hypot(handed_at[0] - p0[0] - GOAL_N, handed_at[1] - p0[1]) if handed_at else float("nan")
    report(f"{ap.name} {name}", seconds=took, clearance_m=clearance,
           crossed_east_m=crossings[0] if crossings else float("nan"), crossings=len(crossings),
           handed_over_off_m=handed_off, ended=ended)
    return dict(clearance=clearance, crossings=crossings, handed_off=handed_off)


def test_5_a_mission_through_a_walls_door_with_the_planner(ap):
    r = door_mission(ap, 1)
    assert r["clearance"] > 0.0, f"inside a wall (the estimate): {r}"
    door = door_of(ap)
    assert r["crossings"] and all(door[0] < x < door[1] for x in r["crossings"]), f"crossed the wall's line: {r}"
    assert r["handed_off"] < 0.75, f"not handed over at the goal: {r}"


def test_6_the_door_mission_by_the_method_alone_never_enters_the_wall(ap):
    # The same mission without the planning layer, for comparison: whether it gets through is
    # reported (the bridge hands the vehicle back in Hold after FP_STALL_HOLD_T when it does
    # not), that it keeps out of the wall is asserted.
    r = door_mission(ap, 0)
    assert r["clearance"] > 0.0, f"inside a wall (the estimate): {r}"
