"""Small pymavlink helpers shared by fieldpilot's tools and tests: start `fieldpilot sim`
on ephemeral ports, load QGC .plan / WPL files, run the mission upload protocol, wait for
messages with timeouts. Nothing here sleeps and then asserts: every wait is for a message,
bounded by a timeout.
"""
import json
import math
import os
import socket
import struct
import subprocess
import threading
import time

# MAVLink 2 with the ardupilotmega dialect (common + OBSTACLE_DISTANCE_3D), before pymavlink
# is imported anywhere (mavutil reads these at import time).
os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAV_RESULT_ACCEPTED = 0
MISSION_STATE_COMPLETE = 5


def fieldpilot_binary():
    """Path of the release binary (built by the test command before the Python tests)."""
    exe = os.environ.get("FIELDPILOT_BIN", os.path.join(ROOT, "target", "release", "fieldpilot"))
    if not os.path.exists(exe):
        raise FileNotFoundError(f"{exe} not found: run `cargo build --release` first")
    return exe


def free_udp_port():
    """A port nobody listens on right now (bound and released)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class SimProcess:
    """`fieldpilot sim ARGS` as a subprocess, started once it printed "ready". Its output
    (stdout and the tracing log on stderr) is drained by a thread into `lines`, so a long
    run never blocks on a full pipe. `bound` holds the bound addresses: {"onboard": [...],
    "gcs": [...]}, one per vehicle."""

    def __init__(self, *args, timeout=10.0):
        self.proc = subprocess.Popen([fieldpilot_binary(), "sim"] + [str(a) for a in args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines, self.bound = [], {"onboard": [], "gcs": []}
        deadline = time.time() + timeout
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("fieldpilot sim exited: " + "".join(self.lines))
            self.lines.append(line)
            parts = line.split()
            # "fieldpilot sim: vehicle 1 gcs 127.0.0.1:PORT -> ..."
            if len(parts) >= 6 and parts[2] == "vehicle" and parts[4] in self.bound:
                self.bound[parts[4]].append(parts[5])
            if line.strip() == "fieldpilot sim: ready":
                break
            if time.time() > deadline:
                self.proc.kill()
                raise TimeoutError("fieldpilot sim did not get ready: " + "".join(self.lines))
        self._drain = threading.Thread(target=self._read, daemon=True)
        self._drain.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def stop(self, timeout=10.0):
        """SIGINT (the sim prints its summary), then wait; returns everything it printed."""
        if self.proc.poll() is None:
            self.proc.send_signal(2)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._drain.join(timeout=5)
        return "".join(self.lines)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class Sim:
    """`fieldpilot sim` as a subprocess, with a pymavlink connection on its onboard link of
    vehicle 1 (the script is the partner the sim sends to; ephemeral ports throughout)."""

    def __init__(self, *args, vehicles=1, source_system=245, source_component=190, timeout=10.0):
        self.gcs_sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_sink.bind(("127.0.0.1", 0))
        self.conns = []
        ports = []
        for _ in range(vehicles):
            c = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=source_system,
                                           source_component=source_component)
            self.conns.append(c)
            ports.append(c.port.getsockname()[1])
        # Consecutive remote ports are what the sim uses for vehicle i; with one vehicle any
        # port works, with several the test asks for a contiguous block.
        base = ports[0]
        if vehicles > 1 and ports != list(range(base, base + vehicles)):
            for c in self.conns:
                c.close()
            self.conns = []
            base = None
            for _ in range(50):
                p0 = free_udp_port()
                try:
                    cs = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p0 + i}", source_system=source_system,
                                                     source_component=source_component) for i in range(vehicles)]
                except OSError:
                    continue
                self.conns, base = cs, p0
                break
            if base is None:
                raise RuntimeError("no block of free UDP ports")
        cmd = [fieldpilot_binary(), "sim", "--vehicles", str(vehicles), "--onboard-port", "0",
               "--gcs-port", "0", "--onboard-remote", str(base),
               "--gcs-remote", str(self.gcs_sink.getsockname()[1])] + list(args)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = []
        deadline = time.time() + timeout
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("fieldpilot sim exited: " + "".join(self.lines))
            self.lines.append(line)
            if line.strip() == "fieldpilot sim: ready":
                break
        else:
            raise TimeoutError("fieldpilot sim did not get ready")
        self.mav = self.conns[0]
        for c in self.conns:
            if c.wait_heartbeat(timeout=timeout) is None:
                raise TimeoutError("no heartbeat from the sim")

    def close(self):
        """Stops the sim (SIGINT, so it prints its summary and flushes its tlog)."""
        if self.proc.poll() is None:
            self.proc.send_signal(2)
            try:
                out, _ = self.proc.communicate(timeout=10)
                self.lines.append(out)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        for c in self.conns:
            c.close()
        self.gcs_sink.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def wait(m, types, timeout=10.0, cond=None):
    """The next message of one of `types` (satisfying `cond`), or None after `timeout` s."""
    deadline = time.time() + timeout
    while True:
        left = deadline - time.time()
        if left <= 0:
            return None
        msg = m.recv_match(type=types, blocking=True, timeout=min(left, 1.0))
        if msg is not None and (cond is None or cond(msg)):
            return msg


def param_wire(value, ptype):
    """PARAM_SET's float for `value`: integer types bytewise (PX4's encoding), reals as is."""
    if ptype in (mavutil.mavlink.MAV_PARAM_TYPE_INT32, mavutil.mavlink.MAV_PARAM_TYPE_UINT32,
                 mavutil.mavlink.MAV_PARAM_TYPE_INT8, mavutil.mavlink.MAV_PARAM_TYPE_UINT8,
                 mavutil.mavlink.MAV_PARAM_TYPE_INT16, mavutil.mavlink.MAV_PARAM_TYPE_UINT16):
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def tries_for(loss, fail=1e-6):
    """Tries of a command that must get through a link losing `loss` of the datagrams each
    way: each try fails when the command or its ACK is lost, 1 - (1 - loss)^2 (measured through
    tools/faultproxy.py with 5 % duplication and reordering and 2 ms delay beside 20 % loss:
    856 of 1300 commands to the bridge acknowledged, 0.658, against 0.640), so n tries fail that to the n-th
    power; the fewest with at most `fail` of them failing, at least MAVSDK's 3."""
    per_try = 1.0 - (1.0 - loss) ** 2
    if per_try <= 0.0:
        return 3
    return max(3, math.ceil(math.log(fail) / math.log(per_try)))


def set_param(m, name, value, ptype=mavutil.mavlink.MAV_PARAM_TYPE_REAL32, target=(1, 1), timeout=3.0):
    """PARAM_SET until the PARAM_VALUE echo shows `value` (3 tries within `timeout` s: the set
    or its echo can be lost); True if it did."""
    want = param_wire(value, ptype)
    for _ in range(3):
        m.mav.param_set_send(target[0], target[1], name.encode(), want, ptype)
        echo = wait(m, "PARAM_VALUE", timeout=timeout / 3, cond=lambda p: p.param_id == name)
        if echo is not None and struct.pack("<f", echo.param_value) == struct.pack("<f", want):
            return True
    return False


def command(m, cmd, *params, target=(1, 1), timeout=3.0, tries=3):
    """COMMAND_LONG, returns the COMMAND_ACK result (retries like MAVSDK: 3 times by default,
    each with `confirmation` one higher, as the command protocol asks), waiting `timeout` / 3
    for each answer."""
    p = list(params) + [math.nan] * (7 - len(params))
    for confirmation in range(tries):
        m.mav.command_long_send(target[0], target[1], cmd, confirmation, *p)
        ack = wait(m, "COMMAND_ACK", timeout=timeout / 3, cond=lambda a: a.command == cmd)
        if ack is not None:
            return ack.result
    return None


class PlanError(ValueError):
    """A mission file that cannot be flown as it is (the message says why and where)."""


def read_plan(path):
    """Everything `fieldpilot mission --json PATH` reads from a QGC .plan (older shapes and
    complex items included) or WPL file: dict with home, mission, fence, rally (lists of
    MISSION_ITEM_INT field dicts), notes and PX4's verdict. One reader for the simulator and
    the tools: the Rust one. Raises PlanError with its message."""
    r = subprocess.run([fieldpilot_binary(), "mission", "--json", str(path)], capture_output=True, text=True)
    if r.returncode not in (0, 1):
        raise PlanError((r.stderr or r.stdout).strip().removeprefix("fieldpilot mission: "))
    plan = json.loads(r.stdout)
    for items in (plan["mission"], plan["fence"], plan["rally"]):
        for it in items:
            for k in ("param1", "param2", "param3", "param4", "z"):
                if it[k] is None:
                    it[k] = math.nan
    return plan


def load_plan(path):
    """Mission items of a QGC .plan or WPL file as dicts of MISSION_ITEM_INT fields."""
    return read_plan(path)["mission"]


def upload_mission(m, items, target=(1, 1), timeout=5.0, mission_type=0):
    """The mission upload protocol for list `mission_type` (0 mission, 1 fence, 2 rally):
    MISSION_COUNT, answer each MISSION_REQUEST_INT with MISSION_ITEM_INT; returns the
    MISSION_ACK type (0 = accepted) or None on timeout."""
    m.mav.mission_count_send(target[0], target[1], len(items), mission_type)
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = wait(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=deadline - time.time())
        if msg is None:
            return None
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        it = items[msg.seq]
        m.mav.mission_item_int_send(target[0], target[1], msg.seq, it["frame"], it["command"], int(msg.seq == 0),
                                    it["autocontinue"], it["param1"], it["param2"], it["param3"], it["param4"],
                                    it["x"], it["y"], it["z"], mission_type)
    return None


def download_mission(m, target=(1, 1), timeout=5.0):
    """The mission download protocol; returns the list of MISSION_ITEM_INT messages."""
    m.mav.mission_request_list_send(target[0], target[1], 0)
    count = wait(m, "MISSION_COUNT", timeout=timeout)
    if count is None:
        return None
    items = []
    for seq in range(count.count):
        m.mav.mission_request_int_send(target[0], target[1], seq, 0)
        it = wait(m, "MISSION_ITEM_INT", timeout=timeout, cond=lambda x, s=seq: x.seq == s)
        if it is None:
            return None
        items.append(it)
    m.mav.mission_ack_send(target[0], target[1], 0, 0)
    return items


def write_plan(path, waypoints, home=(47.397742, 8.545594, 488.0), radius=0.3):
    """A QGC .plan of NAV_WAYPOINTs [(lat, lon, rel_alt), …] with acceptance `radius`."""
    items = [{"type": "SimpleItem", "doJumpId": i + 1, "command": 16, "frame": 3, "autoContinue": True,
              "params": [0, radius, 0, None, lat, lon, alt]} for i, (lat, lon, alt) in enumerate(waypoints)]
    plan = {"fileType": "Plan", "version": 1, "groundStation": "fieldpilot",
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 1, "hoverSpeed": 1,
                        "globalPlanAltitudeMode": 1, "plannedHomePosition": list(home), "items": items}}
    with open(path, "w") as f:
        json.dump(plan, f, indent=1)
