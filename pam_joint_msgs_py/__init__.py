"""The topic contract of one pam_joint graph: names, types, units, rates and array layouts.

Everything a node publishes or subscribes is defined here, once; nodes, the
recorder, the bag reader and the README table all read it from here.
"""
