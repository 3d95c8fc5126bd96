"""Graph files, launcher, rosbag2-compatible bag tools, reports and the ``quad`` command."""
