description: >
  A mission on the default city without the estimator (the controller, mission and planner use
  the ground truth as odometry): from (-160.5, -240.5) to (159.5, 79.5), 12 buildings next to
  the route missing from the planner's map, found by the lidar in flight. Sim, scan, planner,
  mission and controller in lockstep; the launch ends when the mission does (exit 0 after a
  landing at the goal). Run: quad launch city_mission --record runs/city
nodes:
  - name: sim
    package: quad_sim
    module: sim_node
    parameters:
      - ../vehicle.yaml
      - ../sensors.yaml
      - {start_position_m: [-160.5, -240.5, 0.0], lockstep_participants: [scan], seed: 1,
         clock_period_s: 0.02}
  - name: scan
    package: quad_sim
    module: scan_node
    parameters:
      - {lockstep_report: true, lockstep_wait_for: [planner]}
  - name: planner
    package: quad_planning
    module: planner_node
    remappings: {odom: ground_truth/odom}
    parameters:
      - {algorithm: dstar_lite, mode: grid2d, lockstep: true,
         hidden_ids: [383, 827, 829, 831, 382, 415, 1201, 1606, 381, 395, 871, 1609]}
  - name: controller
    package: quad_control
    module: controller_node
    remappings: {odom: ground_truth/odom}
    parameters: [../vehicle.yaml, ../control.yaml]
  - name: mission
    package: quad_control
    module: mission_node
    remappings: {odom: ground_truth/odom}
    parameters:
      - ../control.yaml
      - {goal: [159.5, 79.5, 0.0], exit_on_complete: true, lockstep: true}
