"""Performance measurement (make bench).

The benchmarks, the middleware floors they compare against and the reference solver of the plant.
"""
