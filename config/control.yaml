# Gains and limits of the controller (quad_control.cascade.CascadeConfig) and the mission
# (quad_control.mission.MissionConfig). A ROS 2 parameter file: the controller node reads the
# cascade.* keys, the mission node the mission.* keys (ros_args --params-file); the scenario
# runner and the tests read the same file through quad_control.config.load_control_config.
# Gains are FCND's parallel form (a = kp_pos e_p + kp_vel e_v + a_ff), starting from a set that
# passes all five FCND scenarios (docs/references.md); where a value differs from FCND's its
# comment says why (our scenarios add sensor noise, drag and heavier vehicles). Frames: map
# ENU, base_link FLU. Write every number with a decimal point (ROS types 0 as an integer).
/**:
  ros__parameters:
    cascade:
      kp_pos_xy: 50.0              # horizontal position gain [1/s^2]; FCND's 30 lags 0.2 m
                                   # behind FCND's figure eight (velocity feed-forward only):
                                   # scenario 5 fails on 3 of 5 seeds with it
      kp_pos_z: 20.0               # vertical position gain [1/s^2] (FCND kpPosZ)
      ki_pos_z: 40.0               # integral of the height error [1/s^3] (FCND KiPosZ)
      ki_vel_z: 20.0               # integral of the vertical velocity error [1/s^2] (PX4's
                                   # velocity integrator): the masses scenario's 1.1 kg vehicle
                                   # (thrust scale 2.2) settles in 1.9 s; without it the
                                   # scenario fails on 3 of 5 seeds
      kp_vel_xy: 15.0              # horizontal velocity gain [1/s]; with kp_pos_xy 50 poles at
                                   # -5 and -10 /s (just overdamped); 17 gains 0.015 m on
                                   # scenario 5, loses as much on scenario 4 and settles a
                                   # tilted start 0.8 s later
      kp_vel_z: 9.0                # vertical velocity gain [1/s] (FCND kpVelZ)
      kp_bank: 32.0                # tilt gain near the goal [1/s]; FCND's 16 (a 62 ms time
                                   # constant) settles scenario 2's 30 rad/s spin too late (4 of
                                   # 5 seeds fail); with kp_pqr 95 the poles are -48 +- 28j /s
      kp_yaw: 4.0                  # yaw gain [1/s]; FCND's 2 turns 0.7 rad too slowly for
                                   # scenario 3 (within 0.1 rad by 1.0 s): it fails every seed
      kp_pqr: [95.0, 95.0, 15.0]   # body-rate gains p, q, r [1/s] (FCND kpPQR, r from 6: the
                                   # yaw-rate loop must be faster than kp_yaw; 6 leaves 0.03
                                   # rad of scenario 3's yaw margin, 15 leaves 0.09)
      max_tilt_rad: 0.7            # largest tilt of the thrust axis from vertical [rad] (FCND)
      max_ascent_mps: 5.0          # largest climb rate [m/s] (FCND maxAscentRate)
      max_descent_mps: 2.0         # largest sink rate [m/s] (FCND maxDescentRate)
      max_speed_xy_mps: 5.0        # largest horizontal speed [m/s] (FCND maxSpeedXY)
      max_accel_xy_mps2: 12.0      # largest horizontal acceleration [m/s^2] (FCND maxHorizAccel)
      integral_limit_mps2: 15.0    # largest acceleration the altitude integrals may add [m/s^2]
                                   # (a vehicle 2.2 times as heavy as modelled needs 1.2 g)
      max_collective_shift_n: 1.0  # how far the mixer may raise the mean rotor thrust to keep
                                   # the roll-pitch torque when the rotors saturate [N per
                                   # rotor] (it may lower it freely): the torque that stops
                                   # scenario 2's spin; with 0.25 it settles 0.01 s before the
                                   # bar's deadline, with 1.0 0.07 s
      integrate_within_m: 0.5      # farther from the height [m], the height integral runs
                                   # only while the gap is not closing (no climb wind-up)
      position_brake_ratio: 0.6    # share of g tan(max_tilt) the position loop plans to stop
                                   # with [1] (square-root law far from the point; the rest is
                                   # margin for re-tilting): scenario 4's 2 m step settles 0.2 s
                                   # sooner, scenario 5's 2.3 m start 3 s sooner
      tilt_brake_ratio: 0.35       # share of the rotors' remaining torque the tilt loop plans
                                   # to stop a rotation with [1]; 0.5 settles scenario 2's spin
                                   # 0.02 s sooner but rings when a tilted start makes the
                                   # position loop swing the goal axis (7 of PX4's 32 attitude
                                   # pairs then miss 4 s)
      accel_filter_s: 0.01         # time constant of the horizontal acceleration command's
                                   # low-pass [s]: FCND's trajectory steps every 20 ms, and an
                                   # unfiltered step asks for the rotors' whole torque
                                   # (scenario 5 then fails on every seed)
      motor_lag_target_s: 0.005    # rotor commands are led so the modelled rotors settle with
                                   # this time constant instead of 10 ms up / 20 ms down [s]
                                   # (0: off): the rotor lag limits the rate loop; without the
                                   # lead scenario 2 fails on 1 of 5 seeds
      gyro_lag_s: 0.004            # how far the measured body rates lag [s] (FCND's 250 Hz
                                   # gyro filter); they are predicted that far ahead with the
                                   # modelled rotor torque: scenario 2 settles 0.02 s sooner
      ground_contact_speed_mps: 0.2  # collective at its minimum and slower than this vertically
                                   # [m/s]: held up by the ground (PX4 ground contact), no
                                   # horizontal force (the tilt limit tipped landings over)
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
      disarm_altitude_m: 0.1       # ground level [m]: a first waypoint this low is on the ground
                                   # (fly at the second's height); the disarm follows touchdown,
                                   # not this height (FCND disarmed below 0.1 m, but the ground
                                   # height is estimated and off by tenths of a metre)
      landing_floor_m: 1.5         # the landing ramp goes this far below the ground height [m]
                                   # (a ground height estimated too high still lands); must
                                   # exceed touchdown_stall_m
      touchdown_speed_mps: 0.2     # touchdown: vertical speed below this [m/s] ...
      touchdown_stall_m: 0.5       # ... and the landing setpoint this far below the vehicle [m]
      touchdown_time_s: 0.5        # ... both for this long [s]: then disarm (PX4 land detector)
      landing_grace_s: 3.0         # position and height lost: a landing longer than its ramp
                                   # to the floor + this [s] is taken as down (a drifting
                                   # estimate may not show the touchdown)
      arm_timeout_s: 5.0           # give up arming after this long [s]
      plan_timeout_s: 10.0         # longest wait for a valid plan [s]: on the ground disarm,
                                   # in flight hover, then land
      corner_speed_fraction_at_90deg: 0.5  # speed through a 90-degree corner / cruise [1]
      # failsafes (docs/mission.md, "Failsafes"); eph/epv: the odometry's horizontal/vertical
      # position sigma
      eph_degraded_m: 0.3          # estimator degraded above this [m]: slow down
      degraded_speed_mps: 2.0      # ... to this path speed [m/s]
      gps_timeout_s: 0.5           # position lost: no GPS fix fused by the EKF for longer than
                                   # this [s] (ekf/diagnostics' gps_age_s; 5 fixes) in flight:
                                   # hold at the last fix on the inertial estimate ...
      eph_lost_m: 0.6              # ... or eph above this [m]: hold on the inertial estimate
      epv_lost_m: 0.4              # height lost too above this [m]: only then does a landing
                                   # with the position lost go down by the clock (a barometer
                                   # keeps epv about 0.2 m without GPS; without it 0.6 m when
                                   # that landing begins)
      position_lost_timeout_s: 5.0  # ... then land where it holds after this long [s]
      overload_timeout_s: 5.0      # the graph overloaded (the controller acting on a stale
                                   # estimate): hold, then land after this long [s]
      position_jump_m: 1.0         # an estimate moving between steps more than its velocity
      position_jump_sigmas: 3.0    # explains by this [m] + this many eph [1] jumped: land there
      arm_max_epv_m: 0.5           # preflight: arm once epv is within this (and eph within
                                   # eph_degraded_m) [m]: the ground height is the armed z
      lidar_timeout_s: 0.5         # lidar lost: no scan for longer than this [s] (5 periods of
                                   # the 10 Hz lidar) in flight: hold where it is ...
      lidar_lost_timeout_s: 10.0   # ... then land where it holds after this long [s]
