# Sensor models of the simulator node (quad_sim.sensors; load_sensor_config reads this file).
# Defaults are FCND's (udacity/FCND-Estimation-CPP config/SimulatedSensors.txt, see
# docs/references.md "FCND vehicle and sensors"); the IMU bias walks are the ADIS16448 values
# (twice the datasheet's) of rotors_simulator's and PX4 SITL's Gazebo IMU plugin.
# Vectors are [x, y, z]: body axes (FLU) for the IMU and the magnetometer noise, map axes
# (east, north, up) for the GPS and the Earth field. "sigma" is a standard deviation per sample
# at the sensor's rate_hz. Write every number with a decimal point (ROS reads 0 as an integer).
sim:
  ros__parameters:
    imu:
      rate_hz: 250.0                        # sample rate [Hz]: the control period (4 ms,
                                            # PX4 SITL's lockstep step)
      accel_sigma: [0.353553, 0.353553, 1.06066]  # accelerometer white noise [m/s^2]: FCND's
                                            # 0.5, 0.5, 1.5 at 500 Hz, the same density
      gyro_sigma: [0.353553, 0.353553, 0.353553]  # gyro white noise [rad/s]: FCND's 0.5 at
                                            # 500 Hz, the same density
      accel_bias_rw: [0.006, 0.006, 0.006]  # accelerometer bias random walk [m/s^2/sqrt(s)]
      gyro_bias_rw: [3.8785e-05, 3.8785e-05, 3.8785e-05]  # gyro bias walk [rad/s/sqrt(s)]
      accel_bias_init: [0.0, 0.0, 0.0]      # accelerometer bias at the first sample [m/s^2]
      gyro_bias_init: [0.0, 0.0, 0.0]       # gyro bias at the first sample [rad/s]
      accel_range_mps2: 58.8399             # accel full scale, clips at +-range [m/s^2] (6 g)
      gyro_range_radps: 34.90658503988659   # gyro full scale per axis [rad/s] (2000 deg/s)
    gps:
      rate_hz: 10.0                         # fix rate [Hz] (FCND dt 0.1 s)
      position_sigma_enu: [0.7, 0.7, 2.0]   # white position noise E, N, U [m] (FCND)
      velocity_sigma_enu: [0.1, 0.1, 0.3]   # white velocity noise E, N, U [m/s] (FCND)
      correlated_sigma_enu: [0.0, 0.0, 0.0]  # Gauss-Markov position error sigma, 0 = off [m]
      correlation_time_s: 60.0              # correlation time of that error [s]
    magnetometer:
      rate_hz: 100.0                        # sample rate [Hz] (FCND dt 0.01 s)
      # WMM2025 at the FCND map origin (37.79248 N, 122.39745 W, 0 m) at 2025.0: declination
      # 12.99 deg east, inclination 61.11 deg, horizontal 22.96 uT, total 47.53 uT.
      field_enu_tesla: [5.1626e-06, 2.23769e-05, -4.16127e-05]  # Earth field E, N, U [T]
      noise_sigma_tesla: [2.3e-06, 2.3e-06, 2.3e-06]  # white noise per body axis [T]; 2.3 uT
      # over the 22.96 uT horizontal field gives FCND's level yaw sigma of 0.1 rad.
    barometer:                              # published as air_pressure: the ISA pressure
                                            # (quad_common.atmosphere) of the map origin's
                                            # altitude + z + these errors, as altitude
      rate_hz: 100.0                        # sample rate [Hz] (FCND SimBaro dt 0.01 s)
      altitude_sigma_m: 0.1                 # white altitude noise [m] (FCND SimBaro Std 0.1)
      drift_rw: 0.01                        # altitude offset random walk [m/sqrt(s)]: 0.6 m/1 h
      drift_init_m: 0.0                     # altitude offset at the first sample [m]
      # near the ground rotor wash raises the pressure: the reading is low by ground_effect_m
      # x thrust / hover thrust x (1 - h / ground_effect_height_m)^2 below that height
      ground_effect_m: 0.5                  # on the ground at hover thrust [m]
      ground_effect_height_m: 1.0           # height where it has faded out [m]
