"""What is already running on this ROS domain, seen from a short-lived probe node."""
from __future__ import annotations

import time
from collections.abc import Sequence


def published_topics(topics: Sequence[str], wait_s: float) -> list[str]:
    """Those of ``topics`` (absolute names) that have publishers on this ROS domain, waiting up
    to ``wait_s`` for discovery (Fast DDS finds a running graph within 0.2-1.8 s, at worst its
    3 s announcement period); returns as soon as one is found. Its own rclpy context: safe to
    call with rclpy initialized or not."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('quad_domain_probe', context=context,
                                 start_parameter_services=False, enable_rosout=False)
        deadline = time.monotonic() + wait_s
        while True:
            found = [topic for topic in topics if node.count_publishers(topic) > 0]
            if found or time.monotonic() >= deadline:
                break
            time.sleep(0.05)
        node.destroy_node()
        return found
    finally:
        rclpy.try_shutdown(context=context)
