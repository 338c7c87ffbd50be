"""Running a whole graph.

The bringup (one process per node), the composed layouts, the batch loop from the command line and
the demo.
"""
