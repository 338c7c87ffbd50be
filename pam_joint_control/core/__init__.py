"""The pure core: models, allocator, control laws, duty maps, force loop, references, setpoints,
supervision and the compiled kernels. Floats and NamedTuples in, floats out; no rclpy, no files, no
processes. Everything above it (nodes, batch loop, analysis) calls this same code.
"""
