"""rclpy helpers shared by every node of the stack.

This subpackage is the only part of quad_common that imports rclpy; the core modules of every
package stay ROS-free and import nothing from here.
"""
