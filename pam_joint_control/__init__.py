"""Torque/stiffness control of an antagonistic pneumatic-muscle joint, in layers.

Each subpackage is one layer:

- core: the pure models, control laws, duty maps and kernels; no rclpy, no files, no processes.
- schema: the parameters declared once, the YAML reader and the named scenarios.
- ros: the rclpy glue every node shares.
- nodes: the ROS 2 nodes, one class and its main() per module.
- graph: running a whole graph: bringup, composed layouts, batch loop, demo.
- analysis: reading recorded runs: bag reader, metrics, identification, figures.
- experiments: the paper's experiments (make reproduce) and their report.
- bench: performance measurement (make bench).
- tooling: compiling the kernels and generating the reference tables of docs/.

Beside this package, pam_joint_sim holds the plant and pam_joint_msgs_py the topic contract.

Imports point down only: a layer imports only the layers below it, never one above, so no cycle
can form across layers. test/unit/test_layers.py enforces it.
"""
