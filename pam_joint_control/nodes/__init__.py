"""The ROS 2 nodes, one class and its main() per module.

Reference generator, allocator, muscle force controller (the smc executable), plant simulator (the
valve driver's place) and recorder.
"""
