description: >
  Demo graph: a traffic generator publishing IMU, odometry, path and point-cloud messages, and a
  monitor counting them. Run with `quad launch demo --record runs/demo --duration 5`.
nodes:
  - name: traffic
    package: quad_bringup
    module: traffic_node
    parameters: [../demo.yaml]
  - name: monitor
    package: quad_bringup
    module: monitor_node
    parameters: [../demo.yaml]
    required: false
