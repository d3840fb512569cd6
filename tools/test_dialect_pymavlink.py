"""fieldpilot's own messages from pymavlink: mavgen builds them, and the simulator accepts a
per-motor setpoint and sends ground truth in them."""
import math

import fpmav  # first: MAVLink 2 + ardupilotmega for pymavlink
import fpdialect
from pymavlink import mavutil

MC = mavutil.mavlink


def test_mavgen_round_trip():
    fp = fpdialect.load()
    mav = fp.MAVLink(None, srcSystem=245, srcComponent=191)
    msg = fp.MAVLink_fieldpilot_motor_setpoint_message(1234, 1, 1, 4, 1, [0.5, 0.25, 1.0, 0.0] + [math.nan] * 4)
    buf = msg.pack(mav)
    back = mav.parse_char(bytearray(buf))
    assert back.get_type() == "FIELDPILOT_MOTOR_SETPOINT"
    assert back.time_boot_ms == 1234 and list(back.motors[:4]) == [0.5, 0.25, 1.0, 0.0]


def test_the_sim_flies_motor_setpoints_and_sends_ground_truth():
    fp = fpdialect.load()
    with fpmav.Sim("--speed", "2") as sim:
        m = sim.mav
        m.mav = fp.MAVLink(m, srcSystem=245, srcComponent=191)  # parse fieldpilot's messages too
        m.mav.robust_parsing = True
        assert fpmav.command(m, MC.MAV_CMD_SET_MESSAGE_INTERVAL, fp.MAVLINK_MSG_ID_FIELDPILOT_GROUND_TRUTH, 100000) == 0
        gt = fpmav.wait(m, "FIELDPILOT_GROUND_TRUTH", timeout=3)
        assert gt is not None and abs(gt.position[2]) < 0.1, "on the ground"
        assert fpmav.command(m, MC.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0

        def motors(u):
            m.mav.send(fp.MAVLink_fieldpilot_motor_setpoint_message(0, 1, 1, 4, 0, [u] * 4 + [math.nan] * 4))

        motors(0.75)
        assert fpmav.command(m, MC.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
        m.mav.send(fp.MAVLink_fieldpilot_motor_setpoint_message(0, 1, 1, 4, 0, [1.5] * 4 + [math.nan] * 4))
        assert fpmav.wait(m, "STATUSTEXT", timeout=3, cond=lambda s: "OutOfRange" in s.text) is not None
        rose = None
        for _ in range(100):
            motors(0.75)
            gt = fpmav.wait(m, "FIELDPILOT_GROUND_TRUTH", timeout=1)
            if gt is not None and gt.position[2] < -0.3:
                rose = gt
                break
        assert rose is not None, "equal motor commands above hover lift it"
        assert min(rose.rotor_rpm) > 10000
