<?xml version="1.0"?>
<!--
  fieldpilot's own MAVLink messages. Only fieldpilot's messages are defined here; the
  standard ones come from the upstream common.xml that this file includes (mavgen and
  mavlink-bindgen both resolve the include from their own copy; none is copied in here).
  Message ids 52500-52599 are reserved for fieldpilot. See dialects/README.md.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="FIELDPILOT_MOTOR_SETPOINT_FLAGS" bitmask="true">
      <description>Flags of FIELDPILOT_MOTOR_SETPOINT.</description>
      <entry value="1" name="FIELDPILOT_MOTOR_SETPOINT_FLAGS_LOCKSTEP">
        <description>time_boot_ms is the time of the simulator state the setpoint was computed from; in lockstep the simulator advances once every vehicle under offboard control has answered for that time.</description>
      </entry>
    </enum>
    <enum name="FIELDPILOT_HIT">
      <description>What a simulated vehicle collided with.</description>
      <entry value="1" name="FIELDPILOT_HIT_FLOOR">
        <description>The floor (too fast or too tilted to count as a landing).</description>
      </entry>
      <entry value="2" name="FIELDPILOT_HIT_CEILING">
        <description>The ceiling.</description>
      </entry>
      <entry value="3" name="FIELDPILOT_HIT_CYLINDER">
        <description>A cylinder of the world; index is its position in the world file.</description>
      </entry>
      <entry value="4" name="FIELDPILOT_HIT_VEHICLE">
        <description>Another vehicle; index is its vehicle index (system id minus one).</description>
      </entry>
      <entry value="5" name="FIELDPILOT_HIT_BOX">
        <description>An oriented box of the world (a wall, a shelf); index is its position among the world file's boxes.</description>
      </entry>
      <entry value="6" name="FIELDPILOT_HIT_PRISM">
        <description>A vertical prism of the world (a building); index is its position among the world file's prisms.</description>
      </entry>
    </enum>
    <enum name="FIELDPILOT_APF_VARIANT">
      <description>Controller variants of the paper (Xi et al., Drones 2024, 8, 85, section 5.2).</description>
      <entry value="1" name="FIELDPILOT_APF_VARIANT_FULL">
        <description>Target velocity from the repulsive force's time derivative with radial cancellation (Eq. 22-25).</description>
      </entry>
      <entry value="2" name="FIELDPILOT_APF_VARIANT_NO_RADIAL_CANCELLATION">
        <description>Target velocity without the radial cancellation of Eq. 24.</description>
      </entry>
      <entry value="3" name="FIELDPILOT_APF_VARIANT_NO_VELOCITY">
        <description>Repulsion pushes the target position only; no velocity terms.</description>
      </entry>
      <entry value="4" name="FIELDPILOT_APF_VARIANT_FIELDPILOT">
        <description>fieldpilot's method: variant 1 with the force shaped so that gaps the vehicle fits through do not hold it off (corridor, chosen side, escape when there is no progress).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52500" name="FIELDPILOT_MOTOR_SETPOINT">
      <description>Per-motor command from a companion computer to the fieldpilot simulator (no standard MAVLink message carries per-motor commands in flight). Motor order is the vehicle file's (Omega_1..Omega_4 of the paper's Eq. 5). A value v in [0, 1] maps linearly onto the vehicle's PWM range, pwm = pwm_min + v (pwm_max - pwm_min); NaN marks an unused slot. A setpoint with a value outside [0, 1] or NaN in a used slot is rejected and counted, never applied.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time of the state this setpoint was computed from (simulator boot time).</field>
      <field type="uint8_t" name="target_system">System ID of the vehicle.</field>
      <field type="uint8_t" name="target_component">Component ID of the vehicle's autopilot.</field>
      <field type="uint8_t" name="count">Number of used slots in motors (4 for a quadrotor).</field>
      <field type="uint8_t" name="flags" enum="FIELDPILOT_MOTOR_SETPOINT_FLAGS" display="bitmask">Flags.</field>
      <field type="float[8]" name="motors">Normalised motor commands, 0..1 over the PWM range; NaN = unused.</field>
    </message>
    <message id="52501" name="FIELDPILOT_APF_STATUS">
      <description>State of fieldpilot's APF layer for the ground station, sent by the bridge a few times a second. Vectors are in LOCAL_NED.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp of the state it was computed from.</field>
      <field type="uint8_t" name="variant" enum="FIELDPILOT_APF_VARIANT">Controller variant in use.</field>
      <field type="uint8_t" name="obstacle_count">Obstacles within the sensing range d.</field>
      <field type="float[3]" name="pushed_target" units="m">Target position after clipping and the APF push (Eq. 21), LOCAL_NED.</field>
      <field type="float[3]" name="repulsive_force" units="m">Sum of repulsive forces F_rep (Eq. 23); the paper adds it to position errors, so it is in metres.</field>
      <field type="float[3]" name="target_velocity" units="m/s">Target velocity v_tar (Eq. 22), LOCAL_NED.</field>
      <field type="float" name="nearest_obstacle_distance" units="m">Horizontal distance to the closest obstacle point; NaN if none in range.</field>
      <extensions/>
      <field type="float" name="stalled_time" units="s">Time without progress towards the goal (the distance not shrinking by 0.2 m); 0 while progressing.</field>
      <field type="uint8_t" name="escaping">1 while fieldpilot's method escapes a stall to the freer side.</field>
      <field type="uint8_t" name="plan_mode">The planning layer above the method: 0 off, 1 direct (the goal itself), 2 detour (a subgoal over the local map).</field>
      <field type="float[3]" name="subgoal" units="m">The point the APF layer flies to, LOCAL_NED: the goal, or the planner's subgoal on a detour; NaN with the planner off.</field>
      <field type="uint16_t" name="map_cells">Occupied cells of the planner's local map (0.1 m); 0 with the planner off.</field>
      <field type="uint16_t" name="replans">Searches the planner has run since the goal was set (saturates at 65535).</field>
    </message>
    <message id="52502" name="FIELDPILOT_GROUND_TRUTH">
      <description>The simulator's true state of one vehicle (no estimation error), LOCAL_NED about the vehicle's home, body FRD. Sent by fieldpilot sim for evaluation and logging; a real autopilot does not send it.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulator time.</field>
      <field type="float[3]" name="position" units="m">Position, LOCAL_NED (x north, y east, z down).</field>
      <field type="float[3]" name="velocity" units="m/s">Velocity, LOCAL_NED.</field>
      <field type="float[4]" name="q">Attitude quaternion body FRD to LOCAL_NED, w x y z.</field>
      <field type="float[3]" name="body_rates" units="rad/s">Body rates, FRD.</field>
      <field type="float[4]" name="rotor_rpm" units="rpm">Rotor speeds, vehicle-file order.</field>
      <field type="float" name="min_clearance" units="m">Smallest gap between this vehicle's collision sphere and any obstacle or other vehicle.</field>
    </message>
    <message id="52503" name="FIELDPILOT_COLLISION">
      <description>A simulated vehicle collided; it stops where it hit (and stays an obstacle). Sent once per collision, with a STATUSTEXT.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulator time of the hit.</field>
      <field type="uint8_t" name="hit" enum="FIELDPILOT_HIT">What it hit.</field>
      <field type="uint16_t" name="index">Cylinder, box, prism or vehicle index (by hit); 0 for floor and ceiling.</field>
      <field type="float[3]" name="position" units="m">Where, LOCAL_NED.</field>
      <field type="float" name="speed" units="m/s">Speed at the hit.</field>
    </message>
  </messages>
</mavlink>
