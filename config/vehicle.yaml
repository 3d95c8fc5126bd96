# The quadcopter's physical parameters (quad_common.vehicle.VehicleParams), FCND's values
# (udacity/FCND-Controls-CPP). A ROS 2 parameter file: any node takes it with --params-file and
# sees the keys as vehicle.<name>. Write every number with a decimal point so ROS types it as a
# double (array). Rotor order: 0 front-left, 1 front-right, 2 rear-left, 3 rear-right (X frame).
# Frames: body FLU (x forward, y left, z up), world map ENU.
/**:
  ros__parameters:
    vehicle:
      # total mass [kg]
      mass_kg: 0.5
      # distance of each rotor from the geometric centre [m]; moment arm per axis L/sqrt(2)
      arm_length_m: 0.17
      # principal moments of inertia about the centre of mass, Ixx Iyy Izz, FLU [kg m^2]
      inertia_kgm2: [0.0023, 0.0023, 0.0046]
      # yaw reaction torque per newton of rotor thrust [N m/N]
      kappa_m: 0.016
      # idle thrust of one armed rotor [N]; disarmed rotors give 0
      thrust_min_n: 0.1
      # largest thrust of one rotor [N]
      thrust_max_n: 4.5
      # first-order time constant of a rising rotor thrust [s]
      motor_tau_up_s: 0.01
      # first-order time constant of a falling rotor thrust [s]
      motor_tau_down_s: 0.02
      # linear drag on the air-relative velocity per map axis E, N, U [N s/m]
      drag_linear_ns_per_m: [0.1, 0.1, 0.15]
      # centre of mass relative to the geometric centre, FLU [m]
      com_offset_m: [0.0, 0.0, 0.0]
      # magnitude of gravity, acting along -z of map [m/s^2]
      gravity_mps2: 9.80665
