"""The rclpy glue every node shares: the hot loop, process runtime, parameter declaration from the
schemas, diagnostics and the checks each incoming message passes.
"""
