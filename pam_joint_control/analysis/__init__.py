"""Reading recorded runs, without rclpy.

The bag reader, tracking metrics, identification, feasibility, figures and the pam_joint_inspect
command.
"""
