"""Parameters declared once, without rclpy.

Each node's schema (type, default, bounds, unit, description), the YAML reader that resolves them
as rcl does, and the named scenarios.
"""
