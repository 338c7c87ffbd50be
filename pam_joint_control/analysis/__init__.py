"""Reading recorded runs: bag reader, tracking metrics, identification, feasibility, figures and the
pam_joint_inspect command. No rclpy.
"""
