"""Performance measurement (make bench): benchmarks, the middleware floors they compare against and
the reference solver of the plant.
"""
