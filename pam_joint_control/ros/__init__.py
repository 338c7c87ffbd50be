"""The rclpy glue every node shares.

The hot loop, process runtime, parameter declaration from the schemas, diagnostics and the checks
each incoming message passes.
"""
