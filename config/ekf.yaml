# The EKF (quad_estimation.config.EkfConfig, quad_estimation.ekf.Ekf): noise, gates, timeouts,
# initial uncertainty. A ROS 2 parameter file: the ekf node reads the ekf.* keys (ros_args
# --params-file); the tests and ROS-free users read the same file through
# quad_estimation.config.load_ekf_config. Frames: map ENU, base_link FLU; vectors [x, y, z] of
# the frame named. Noise is given as white-noise densities: the simulator's (FCND's)
# per-sample sigma at rate r is density * sqrt(r), e.g. 0.5 m/s^2 at 500 Hz = 0.02236 * 22.36.
# The sensor values mirror config/sensors.yaml (the simulator's, FCND's); mass and drag of the
# drag model come from config/vehicle.yaml. Write every number with a decimal point.
/**:
  ros__parameters:
    ekf:
      gravity_mps2: 9.80665                 # magnitude of gravity, along -z of map [m/s^2]
      # IMU white noise per body axis: FCND 0.5, 0.5, 1.5 m/s^2 and 0.5 rad/s per sample at
      # 500 Hz (config/sensors.yaml), as densities
      accel_noise_density: [0.022360679774997897, 0.022360679774997897, 0.0670820393249937]
                                            # accelerometer [m/s^2/sqrt(Hz)]
      gyro_noise_density: [0.022360679774997897, 0.022360679774997897, 0.022360679774997897]
                                            # gyro [rad/s/sqrt(Hz)]
      accel_bias_rw: [0.006, 0.006, 0.006]  # accelerometer bias random walk [m/s^2/sqrt(s)]
                                            # (the simulator's: ADIS16448 x2)
      gyro_bias_rw: [3.8785e-05, 3.8785e-05, 3.8785e-05]  # gyro bias walk [rad/s/sqrt(s)]
      # GPS: the fix's own covariance is used; these only when it is unknown (-1, zeros, NaN)
      gps_position_sigma_m: [0.7, 0.7, 2.0]   # position noise E, N, U [m] (FCND)
      gps_velocity_sigma_mps: [0.1, 0.1, 0.3]  # velocity noise E, N, U [m/s] (FCND)
      gps_reset_after_s: 5.0                # rejected positions for this long without a break
                                            # are a genuine step: reset to the GPS [s]; shorter
                                            # runs are glitches and stay rejected
      gps_drift_window: 20                  # gated position innovations whose whitened mean is
                                            # tested for a drift [fixes]: 2 s at 10 Hz; 0 = off
      # magnetometer: WMM2025 at the FCND map origin (37.79248 N, 122.39745 W) at 2025.0,
      # declination 12.99 deg east; config/sensors.yaml's field. Must match the site.
      mag_field_enu_tesla: [5.1626e-06, 2.23769e-05, -4.16127e-05]  # Earth field E, N, U [T]
      mag_noise_tesla: 2.3e-06              # noise per body axis when a reading's covariance is
                                            # unknown [T] (0.1 rad of yaw, FCND)
      mag_field_tolerance: 0.3              # readings whose magnitude is off the reference by
                                            # more than this fraction are rejected [1]
      # barometer (sim's air_pressure, sensor_msgs/FluidPressure): the ISA pressure altitude
      # (quad_common.atmosphere) less the map origin's is the height plus an offset, a state
      # the GPS height pins down (PX4 EKF2's baro bias against GNSS height)
      baro_enabled: true                    # fuse the barometer [bool]
      baro_sigma_m: 0.1                     # white noise when a reading's variance is unknown
                                            # (0) [m] (FCND SimBaro)
      baro_bias_rw: 0.01                    # random walk of the baro offset [m/sqrt(s)]
      baro_reset_after_s: 5.0               # rejected readings for this long without a break
                                            # fix the offset anew (a pressure step) [s]
      baro_ground_effect_deadzone_m: 1.0    # near the ground rotor wash makes the baro read
                                            # low: negative innovations inside this are not
                                            # fused, larger ones reduced by it [m] (PX4
                                            # EKF2_GND_EFF_DZ; 0: off)
      baro_ground_effect_height_m: 1.5      # ... while the estimated height is below this [m]
                                            # (the sim's effect fades at 1 m; PX4
                                            # EKF2_GND_MAX_HGT)
      # drag model: thrust is along body z, so the body x, y specific force is the drag of the
      # air-relative velocity (mass and drag from config/vehicle.yaml); adds 2 wind states
      drag_fusion: true                     # fuse it [bool]; without it there is no bound on
                                            # the horizontal drift when GPS is lost
      drag_window_samples: 5                # IMU samples averaged per drag update [1] (50 Hz)
      drag_model_sigma_mps2: 0.02           # drag model error per body axis [m/s^2]
      drag_min_height_m: 0.5                # fused only above this height [m]: on the
                                            # ground the drag model does not hold (PX4)
      wind_rw: 0.01                         # horizontal wind random walk [m/s/sqrt(s)]: steady
                                            # wind; 0.05 (PX4's default) for gusty air
      # gates and timeouts
      gate_probability: 0.999               # chi-square gate of every update [1]: NIS above
                                            # chi2.ppf(0.999, dof) (10.83, 13.82, 16.27) rejected
      degraded_after_s: 5.0                 # no accepted GPS position or velocity for this long
                                            # flags the horizontal solution degraded [s] (PX4)
      accel_clip_mps2: 58.8399              # accelerometer full scale (sensors.yaml): a reading
                                            # at it was clipped (a hard touchdown) [m/s^2]
      clip_velocity_sigma_mps: 1.0          # ... and raises the velocity sigma by this [m/s]
                                            # (PX4 EKF2 on clipping); 0 for the range: off
      max_imu_dt_s: 0.02                    # a longer IMU gap is bridged in steps of this [s]
      max_imu_gap_s: 1.0                    # an IMU time jump longer than this either way (a
                                            # dropout, a restarted clock) restarts the filter,
                                            # which re-initializes from the sensors [s]
      max_measurement_lag_s: 0.1            # measurements further than this from the last IMU
                                            # sample are rejected [s]
      # initialization: from the first GPS fix, the averaged accelerometer and the magnetometer
      init_imu_samples: 25                  # accelerometer samples averaged for roll, pitch [1]
      init_velocity_sigma_mps: 0.5          # velocity sigma if the fix has no velocity [m/s]
      init_tilt_sigma_rad: 0.05             # roll and pitch sigma [rad]
      init_yaw_sigma_rad: 0.2               # yaw sigma [rad]
      init_accel_bias_sigma_mps2: 0.1       # accelerometer bias sigma per axis [m/s^2]
      init_gyro_bias_sigma_radps: 0.01      # gyro bias sigma per axis [rad/s] (0.57 deg/s)
      init_wind_sigma_mps: 2.0              # horizontal wind sigma per axis [m/s]
      init_baro_bias_sigma_m: 100.0         # baro offset sigma [m]: unknown, the first reading
                                            # fixes it
