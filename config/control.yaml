# Gains and limits of the controller (quad_control.cascade.CascadeConfig) and the mission
# (quad_control.mission.MissionConfig). A ROS 2 parameter file: the controller node reads the
# cascade.* keys, the mission node the mission.* keys (ros_args --params-file); the scenario
# runner and the tests read the same file through quad_control.config.load_control_config.
# Gains are FCND's parallel form (a = kp_pos e_p + kp_vel e_v + a_ff), the set REFERENCE_BARS
# reports to pass all five FCND scenarios, except kp_vel_xy (see its comment). Frames: map ENU,
# base_link FLU. Write every number with a decimal point (ROS types 0 as an integer).
/**:
  ros__parameters:
    cascade:
      kp_pos_xy: 30.0              # horizontal position gain [1/s^2] (FCND kpPosXY)
      kp_pos_z: 20.0               # vertical position gain [1/s^2] (FCND kpPosZ)
      ki_pos_z: 40.0               # integral of the height error [1/s^3] (FCND KiPosZ)
      kp_vel_xy: 11.0              # horizontal velocity gain [1/s]; FCND's 13 is overdamped
                                   # (a pole at -3/s): 11 is near critical damping and settles
                                   # a 2 m step within 0.1 m in 1.2 s instead of 1.5 s
      kp_vel_z: 9.0                # vertical velocity gain [1/s] (FCND kpVelZ)
      kp_bank: 16.0                # roll-pitch gain [1/s] (FCND kpBank; 12 fails scenario 2)
      kp_yaw: 2.0                  # yaw gain [1/s] (FCND kpYaw)
      kp_pqr: [95.0, 95.0, 6.0]    # body-rate gains p, q, r [1/s] (FCND kpPQR)
      max_tilt_rad: 0.7            # largest tilt of the thrust axis from vertical [rad] (FCND)
      max_ascent_mps: 5.0          # largest climb rate [m/s] (FCND maxAscentRate)
      max_descent_mps: 2.0         # largest sink rate [m/s] (FCND maxDescentRate)
      max_speed_xy_mps: 5.0        # largest horizontal speed [m/s] (FCND maxSpeedXY)
      max_accel_xy_mps2: 12.0      # largest horizontal acceleration [m/s^2] (FCND maxHorizAccel)
      integral_limit_mps2: 15.0    # largest acceleration the altitude integral may add [m/s^2]
                                   # (a vehicle 2.2 times as heavy as modelled needs 1.2 g)
      integrate_within_m: 0.5      # farther from the height [m], the altitude integral runs
                                   # only while the gap is not closing (no climb wind-up)
      max_collective_shift_n: 0.25  # how far the mixer may move the mean rotor thrust to keep
                                   # the attitude torques when the rotors saturate [N per rotor]
    mission:
      cruise_speed_mps: 5.0        # speed along the path between waypoints [m/s]
      max_accel_mps2: 3.0          # deceleration before corners and the final stop [m/s^2]
      deadband_m: 1.0              # dead-band at intermediate waypoints at rest [m] (FCND 1.0)
      deadband_per_speed_s: 0.3    # its growth with speed [m per m/s] (the thesis' future work)
      safety_distance_m: 1.0       # safety distance at rest [m]
      safety_distance_per_speed_s: 0.5  # its growth with speed [m per m/s]; the cruise speed is
                                   # capped so that it stays within planner_margin_m
      planner_margin_m: 5.0        # the planner's inflation margin [m] (quad_planning GridConfig)
      arrival_radius_m: 0.2        # land once horizontally this close to the final waypoint [m]
      land_speed_max_mps: 1.0      # ... and horizontally slower than this [m/s] (FCND 1.0)
      takeoff_fraction: 0.95       # takeoff done above this fraction of the flight height (FCND)
      descent_speed_mps: 1.0       # landing descent speed [m/s]
      disarm_altitude_m: 0.1       # disarm below this height above the ground [m] (FCND 0.1)
      arm_timeout_s: 5.0           # give up arming after this long [s]
      plan_timeout_s: 10.0         # longest wait for a valid plan [s]: on the ground disarm,
                                   # in flight hover, then land
      corner_speed_fraction_at_90deg: 0.5  # speed through a 90-degree corner / cruise [1]
