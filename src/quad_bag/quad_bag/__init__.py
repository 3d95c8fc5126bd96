"""rosbag2-compatible MCAP bags: schemas, writer, reader, and the recorder and player nodes.

A bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and ``metadata.yaml`` (version 9), as
ROS 2 Jazzy's rosbag2 with the MCAP storage plugin writes it.
"""
from quad_bag.reader import BagError, BagInfo, TopicInfo, bag_info, read_messages

__all__ = ['BagError', 'BagInfo', 'TopicInfo', 'bag_info', 'read_messages']
