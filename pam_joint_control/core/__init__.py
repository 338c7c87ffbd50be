"""The pure core: floats and NamedTuples in, floats out; no rclpy, no files, no processes.

Models, allocator, control laws, duty maps, force loop, references, setpoints, supervision and the
compiled kernels. Everything above it (nodes, batch loop, analysis) calls this same code.
"""
