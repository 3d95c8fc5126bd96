# Parameters of the demo graph (config/graphs/demo.yaml).
traffic:
  ros__parameters:
    rate_hz: 200.0        # messages per second on each demo topic [Hz]
    duration_s: 0.0       # 0: publish until the graph is stopped [s]
    radius_m: 20.0        # radius of the circle the synthetic vehicle flies [m]
    speed_mps: 5.0        # speed along the circle [m/s]
    points: 64            # points per demo/points cloud
    path_poses: 10        # poses per demo/path message

monitor:
  ros__parameters:
    report_period_s: 1.0  # how often the measured rates are logged [s]
    topics:               # topics to count, "name:pkg/msg/Type"
      - demo/imu:sensor_msgs/msg/Imu
      - demo/odom:nav_msgs/msg/Odometry
      - demo/path:nav_msgs/msg/Path
      - demo/points:sensor_msgs/msg/PointCloud2
