"""Mission-level tests of the whole product: `fieldpilot sim` and `fieldpilot bridge` as separate
processes over loopback UDP, each mission in missions/ flown with avoidance by
tools/run_mission.py. Every wait is bounded."""
import glob
import json
import os
import subprocess
import sys
import tempfile
import time

import fpmav  # first: MAVLink 2 + ardupilotmega before pymavlink is imported
import pytest
import run_mission
from pymavlink import mavutil

# Every mission is flown with the bridge's default controller, fieldpilot's method (issue #15);
# dense_forest.plan is the forest in which the paper's controller 1 stalls (tested below too).
# The warehouse (issue #28) is the real world's: flown below with an estimate and wind, and
# judged by what the method does today.
WAREHOUSE = os.path.join(fpmav.ROOT, "missions", "warehouse.plan")
MISSIONS = sorted(p for p in glob.glob(os.path.join(fpmav.ROOT, "missions", "*.plan")) if p != WAREHOUSE)
DENSE = os.path.join(fpmav.ROOT, "missions", "dense_forest.plan")


def world_of(plan):
    return os.path.join(fpmav.ROOT, "missions", "worlds", os.path.basename(plan).replace(".plan", ".toml"))


def fly_keeping_tlog_on_failure(name, args):
    """run_mission with a tlog of the sim's links, kept under target/test-failures/ (and named
    in the output) only when the mission fails: the faulted runs differ from run to run, and a
    rare failure is only worth something with its log."""
    keep = os.path.join(fpmav.ROOT, "target", "test-failures")
    os.makedirs(keep, exist_ok=True)
    tlog = os.path.join(keep, f"{name}-{os.getpid()}-{int(time.time())}.tlog")
    rc = run_mission.main(args + ["--tlog", tlog])
    if rc == 0:
        os.remove(tlog)
    else:
        print(f"test_missions: the sim's tlog of the failed run kept at {tlog}")
    return rc


def test_there_are_missions():
    assert {os.path.basename(m) for m in MISSIONS} >= {"forest_crossing.plan", "corridor.plan", "trap_escape.plan",
                                                       "dense_forest.plan"}


def fly_the_warehouse(tmp_path, timeout, *extra):
    """The warehouse mission with the sim's `uwb` estimate and 1 m/s of gusting wind from the
    east (logs in tmp_path/logs): run_mission's exit code and report."""
    report = tmp_path / "warehouse.json"
    rc = run_mission.main([WAREHOUSE, "--world", world_of(WAREHOUSE), "--timeout", timeout, "--sim-arg=--estimate=uwb",
                           "--sim-arg=--wind=1,90", *extra, "--report", str(report), "--log-dir", str(tmp_path / "logs")])
    return rc, json.load(open(report))


def test_the_warehouse_through_its_doorway_with_a_uwb_estimate_and_wind(tmp_path):
    # Issue #28: the indoor warehouse (walls, a 1.4 m doorway, shelf aisles, boxes) flown over
    # MAVLink with the sim's `uwb` estimate and 1 m/s of gusting wind from the east. Today's
    # method (issue #29 is the one to fix it) passes the doorway and flies the first aisle
    # (items 0-3), then stalls at the aisle's end, where the next waypoint lies round the middle
    # shelf's corner, and hands the vehicle back in Hold after FP_STALL_HOLD_T: that honest
    # outcome is what this checks, with no collision on the way; the planner's flight of the
    # same mission to its landing is the next test.
    rc, r = fly_the_warehouse(tmp_path, "60", "--stop-on-handback")
    assert r["outcome"] in ("handed_back", "complete"), r
    assert set(r["reached"]) >= {0, 1, 2, 3}, r
    assert not any("Collision" in t for t in r["texts"]), r
    if r["outcome"] == "complete":
        assert rc == 0
    sim_log = (tmp_path / "logs" / "sim.log").read_text()
    assert "estimate uwb, wind 1 m/s from 90" in sim_log, sim_log[:500]


def test_the_warehouse_to_its_landing_with_the_planner_a_uwb_estimate_and_wind(tmp_path):
    # Issue #29: the same flight with the planning layer (--fp-plan) above the method: it goes
    # round the middle shelf's corner where the method alone stalls, and lands. (The planner
    # first kept its progress watch across mission items, so each new waypoint looked stalled
    # at once: it reached items 0-1 of 7 then.)
    rc, r = fly_the_warehouse(tmp_path, "90", "--bridge-arg=--fp-plan")
    assert rc == 0 and r["outcome"] == "complete", r
    assert sorted(r["reached"]) == list(range(r["items"])), r
    assert not any("Collision" in t for t in r["texts"]), r


def test_the_warehouse_with_the_planner_told_its_estimates_delay(tmp_path):
    # Issue #29, rule 8 over MAVLink: the same flight with the bridge told how late the sim's
    # `uwb` ODOMETRY is (FP_EST_DELAY 0.04, the preset's 40 ms), as a user who knows their
    # pipeline sets it: the late estimate is flown forward to now through the vehicle model.
    rc, r = fly_the_warehouse(tmp_path, "90", "--bridge-arg=--fp-plan", "--bridge-arg=--param",
                              "--bridge-arg=FP_EST_DELAY=0.04")
    assert rc == 0 and r["outcome"] == "complete", r
    assert sorted(r["reached"]) == list(range(r["items"])), r
    assert not any("Collision" in t for t in r["texts"]), r


@pytest.mark.parametrize("plan", MISSIONS, ids=os.path.basename)
def test_every_mission_succeeds_without_collision(plan):
    assert run_mission.main([plan, "--world", world_of(plan), "--timeout", "90"]) == 0


def test_the_paper_controller_stalls_in_the_densest_forest_that_the_default_flies():
    # A (0.7, 15) forest in which the paper's controller 1 parks all three vehicles in front of
    # gaps: the mission is flown to its landing by the default (every-mission tests above), and
    # not by controller 1 (the stall test below). Here: the same world in-process, both.
    for controller, summary in (("apf1", "0/3 reached"), ("fieldpilot", "3/3 reached")):
        out = subprocess.run([fpmav.fieldpilot_binary(), "run", "--world", world_of(DENSE), "--controller", controller,
                              "--settle", "0"], capture_output=True, text=True, timeout=120).stdout
        assert summary in out, (controller, out)


def test_a_stall_is_said_and_after_fp_stall_hold_t_the_bridge_hands_back_in_hold(capsys):
    # The paper's controller 1 stalls in the densest forest: the bridge says so after FP_STALL_T
    # (2 s) and, FP_STALL_HOLD_T later (10 s here), hands the vehicle back in Hold.
    rc = run_mission.main([DENSE, "--world", world_of(DENSE), "--timeout", "12",
                           "--bridge-arg=--controller", "--bridge-arg=1",
                           "--bridge-arg=--param", "--bridge-arg=FP_STALL_HOLD_T=10"])
    out = capsys.readouterr().out
    assert rc == 1, "controller 1 does not get through"
    assert "no progress for 2 s" in out and "no progress, handing back (hold)" in out, out[-3000:]
    assert "[1:1] Hold mode" in out, out[-3000:]


def test_the_same_trial_in_process_has_the_same_outcome():
    # `fieldpilot run` flies the mission's world in-process with the trial runner `fieldpilot
    # eval` uses (controller 1, ideal proximity): the vehicle the mission flies reaches too.
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    out = subprocess.run([fpmav.fieldpilot_binary(), "run", "--world", world_of(plan), "--controller", "apf1",
                          "--one-at-a-time", "--settle", "0"], capture_output=True, text=True, timeout=120).stdout
    uav0 = [l for l in out.splitlines() if " uav0 " in l]
    assert uav0 and "reached" in uav0[0], out


@pytest.mark.parametrize("plan", MISSIONS, ids=os.path.basename)
def test_every_mission_succeeds_under_five_percent_loss(plan):
    # Through tools/faultproxy.py between bridge and sim: 5 % of datagrams lost each way. A lost
    # state or setpoint costs a lockstep re-send; lost obstacle readings are bridged by the
    # obstacle hold; lost mission requests are repeated; lost MISSION_ITEM_REACHED is made
    # up by the autopilot's MISSION_CURRENT.
    assert fly_keeping_tlog_on_failure("loss-" + os.path.basename(plan), [
        plan, "--world", world_of(plan), "--timeout", "120", "--loss", "0.05", "--proxy-arg=--seed=3"]) == 0


def test_a_command_across_a_lossy_link_is_tried_as_often_as_its_loss_needs():
    # A try fails when the command or its ACK is lost: at 5 % each way, 9.75 % of tries, and
    # three of them one mission start in a thousand.
    assert fpmav.tries_for(0.0) == 3
    n = fpmav.tries_for(0.05)
    per_try = 1 - 0.95 ** 2
    assert per_try ** n <= 1e-6 < per_try ** (n - 1)
    assert fpmav.tries_for(0.2) > n


@pytest.mark.parametrize("plan", MISSIONS, ids=os.path.basename)
def test_every_mission_survives_loss_duplication_reordering_and_delay_at_once(plan):
    # 5 % lost, 5 % duplicated, 5 % reordered, every datagram delayed 2 ms, both ways. At the end
    # the bridge keeps streaming setpoints and repeating NAV_LAND (every 0.25 s of its clock or
    # the autopilot's) until the autopilot shows Land; a lost NAV_LAND once left the vehicle to
    # the offboard-loss failsafe's Hold about one run in ten (issue #17,
    # tests/regress_17_handback_race.rs).
    args = [plan, "--world", world_of(plan), "--timeout", "120", "--loss", "0.05", "--proxy-arg=--dup=0.05",
            "--proxy-arg=--reorder=0.05", "--proxy-arg=--delay-ms=2", "--proxy-arg=--seed=2"]
    assert fly_keeping_tlog_on_failure("faults-" + os.path.basename(plan), args) == 0


def test_a_mission_succeeds_while_the_gcs_port_is_flooded():
    # 2000 junk datagrams per second (random bytes, truncated frames, heartbeats) at the sim's
    # GCS port while the bridge flies the mission on the onboard link.
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    assert run_mission.main([plan, "--world", world_of(plan), "--flood-gcs", "2000", "--timeout", "90"]) == 0


def test_the_gcs_going_silent_triggers_no_action_by_default_and_the_mission_goes_on():
    # PX4's default NAV_DLL_ACT = 0: "Failsafe: data link lost, no action", the bridge flies on.
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    assert run_mission.main([plan, "--world", world_of(plan), "--gcs-loss-after", "0", "--dll-act", "0",
                             "--timeout", "90"]) == 0


def test_the_gcs_going_silent_with_nav_dll_act_hold_makes_the_bridge_yield_until_mission_start():
    # NAV_DLL_ACT = 1: the autopilot holds, the bridge says it is preempted and stays off for
    # 20 s of simulated time; the GCS comes back ("Data link regained"), MISSION_START, the
    # mission resumes at the autopilot's current item and completes.
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    assert run_mission.main([plan, "--world", world_of(plan), "--gcs-loss-after", "0", "--dll-act", "1",
                             "--timeout", "90"]) == 0


def test_killing_the_bridge_mid_mission_holds_and_a_new_bridge_resumes():
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    assert run_mission.main([plan, "--world", world_of(plan), "--restart-bridge-after", "0", "--timeout", "90"]) == 0


def test_stale_proximity_mid_mission_leads_to_a_hold():
    plan = os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")
    assert run_mission.main([plan, "--world", world_of(plan), "--stale-after", "1.5", "--timeout", "60"]) == 0


def test_a_malformed_mission_is_refused_and_nothing_flies():
    with tempfile.TemporaryDirectory() as d:
        bad = os.path.join(d, "bad.plan")
        with open(os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")) as f:
            p = json.load(f)
        p["mission"]["items"][1]["frame"] = 1  # LOCAL_NED waypoint: MAV_MISSION_UNSUPPORTED_FRAME
        with open(bad, "w") as f:
            json.dump(p, f)
        # Read as PX4 would parse the upload: refused before anything starts (exit 2), the
        # item and the reason named. (The sim's own MISSION_ACK codes: test_sim.py.)
        assert run_mission.main([bad, "--world", world_of(os.path.join(fpmav.ROOT, "missions", "forest_crossing.plan")),
                                 "--timeout", "20"]) == 2


def test_watch_prints_the_vehicle_state():
    port = fpmav.free_udp_port()
    sim = subprocess.Popen([fpmav.fieldpilot_binary(), "sim", "--vehicles", "1", "--speed", "2", "--onboard-port", "0",
                            "--gcs-port", "0", "--onboard-remote", str(fpmav.free_udp_port()), "--gcs-remote", str(port)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([os.sys.executable, os.path.join(fpmav.ROOT, "tools", "watch.py"), "--url",
                              f"udpin:127.0.0.1:{port}", "--count", "2"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert "Hold" in out.stdout and "disarmed" in out.stdout and "on ground" in out.stdout, out.stdout
    finally:
        sim.send_signal(2)
        sim.communicate(timeout=10)


def test_bridge_parameters_over_mavlink_and_from_a_toml_file():
    world = os.path.join(fpmav.ROOT, "missions", "worlds", "corridor.toml")
    with tempfile.TemporaryDirectory() as d:
        cfg = os.path.join(d, "bridge.toml")
        with open(cfg, "w") as f:
            f.write("[apf]\nclip_m = 0.7\n[bridge]\nstale_s = 0.4\n")
        gcs, sim, bridge, _ = run_mission.launch(world, "5", ["--config", cfg])
        try:
            bridge_id = (1, run_mission.BRIDGE)

            def read(name):
                gcs.mav.param_request_read_send(*bridge_id, name.encode(), -1)
                p = fpmav.wait(gcs, "PARAM_VALUE", timeout=3,
                               cond=lambda p: p.param_id == name and p.get_srcComponent() == run_mission.BRIDGE)
                return None if p is None else p.param_value

            assert abs(read("FP_CLIP") - 0.7) < 1e-6, "from the TOML file"
            assert abs(read("FP_STALE_S") - 0.4) < 1e-6
            gcs.mav.param_set_send(*bridge_id, b"FP_CLIP", 0.6, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            p = fpmav.wait(gcs, "PARAM_VALUE", timeout=3, cond=lambda p: p.param_id == "FP_CLIP")
            assert abs(p.param_value - 0.6) < 1e-6
            gcs.mav.param_set_send(*bridge_id, b"FP_LAMBDA", -1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            why = fpmav.wait(gcs, "STATUSTEXT", timeout=3, cond=lambda s: s.text.startswith("FP_LAMBDA:"))
            assert why is not None and "apf.lambda must be finite" in why.text, why
            assert abs(read("FP_LAMBDA") - 0.18) < 1e-6, "unchanged"
            gcs.mav.param_request_list_send(*bridge_id)
            names = set()
            while True:
                p = fpmav.wait(gcs, "PARAM_VALUE", timeout=2, cond=lambda p: p.get_srcComponent() == run_mission.BRIDGE)
                if p is None:
                    break
                names.add(p.param_id)
                if len(names) == p.param_count:
                    break
            assert {"FP_LAMBDA", "FP_VARIANT", "FP_OUTPUT", "FP_STALE_S"} <= names
        finally:
            run_mission.stop(bridge, sim)
            gcs.close()
    bad = subprocess.run([fpmav.fieldpilot_binary(), "bridge", "--config", "/nonexistent.toml"], capture_output=True,
                         text=True, timeout=10)
    assert bad.returncode == 1 and "cannot read" in bad.stderr


def test_a_simulator_restart_under_a_running_bridge_clears_its_goal():
    # Fixed ports so the restarted sim is where the bridge sends; the bridge notices the clock
    # going back, says so, and stops commanding (the new vehicle is landed and disarmed).
    world = os.path.join(fpmav.ROOT, "missions", "worlds", "corridor.toml")
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=245, source_component=190)
    onboard, gcs_port = fpmav.free_udp_port(), fpmav.free_udp_port()

    def start_sim():
        p = subprocess.Popen([fpmav.fieldpilot_binary(), "sim", "--world", world, "--vehicles", "1", "--start-in-air",
                              "--speed", "2", "--onboard-port", str(onboard), "--gcs-port", str(gcs_port),
                              "--onboard-remote", str(fpmav.free_udp_port()),
                              "--gcs-remote", str(gcs.port.getsockname()[1])],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for line in p.stdout:
            if line.strip() == "fieldpilot sim: ready":
                return p
        raise RuntimeError("sim did not start")

    sim = start_sim()
    bridge = subprocess.Popen([fpmav.fieldpilot_binary(), "bridge", "--autopilot", f"udpout://127.0.0.1:{onboard}",
                               "--goto", "0,-2,-2.5"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert fpmav.wait(gcs, "STATUSTEXT", timeout=20, cond=lambda s: "flying with avoidance" in s.text) is not None
        # Let the first sim's clock run well ahead of where the new one will be when the
        # bridge first hears from it (within the bridge's 1 Hz heartbeat).
        assert fpmav.wait(gcs, "SYSTEM_TIME", timeout=20, cond=lambda t: t.time_boot_ms > 8000) is not None
        run_mission.stop(sim)
        sim = start_sim()
        note = fpmav.wait(gcs, "STATUSTEXT", timeout=20, cond=lambda s: "autopilot rebooted" in s.text)
        assert note is not None and note.get_srcComponent() == run_mission.BRIDGE
    finally:
        run_mission.stop(bridge, sim)
        gcs.close()


def test_run_mission_reads_older_and_complex_plans_and_refuses_unflyable_ones_without_a_traceback():
    # Issue #13: run_mission.py died with a Python traceback on an older-format or complex-item
    # plan. Plans are now read by `fieldpilot mission --json`, as QGC reads them.
    with tempfile.TemporaryDirectory() as d:
        def write(name, obj):
            path = os.path.join(d, name)
            with open(path, "w") as f:
                f.write(obj if isinstance(obj, str) else json.dumps(obj))
            return path
        older = write("older.plan", {"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [
            {"type": "missionItem", "command": 22, "frame": 3, "autoContinue": True, "param1": 0, "param2": 0,
             "param3": 0, "param4": 0, "coordinate": [47.3978, 8.5456, 5]}]}})
        survey = write("survey.plan", {"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [
            {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "TransectStyleComplexItem": {"Items": [
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                 "params": [0, 0, 0, None, 47.3979, 8.5457, 10]}]}}]}})
        assert [i["command"] for i in fpmav.load_plan(older)] == [22]
        assert [i["command"] for i in fpmav.load_plan(survey)] == [16]
        scan = write("scan.plan", {"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [
            {"type": "ComplexItem", "complexItemType": "StructureScan"}]}})
        world = world_of(MISSIONS[0])
        for path, needle in ((scan, "StructureScan"), (write("junk.plan", "{not json"), "not a QGC plan"),
                             (os.path.join(d, "missing.plan"), "cannot read")):
            r = subprocess.run([sys.executable, os.path.join(fpmav.ROOT, "tools", "run_mission.py"),
                                path, "--world", world], capture_output=True, text=True, timeout=60)
            assert r.returncode == 2, r.stdout + r.stderr
            assert needle in r.stderr and "Traceback" not in r.stderr, r.stderr
