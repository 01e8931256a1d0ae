"""Perception: grasp maps, target masks, detection, geometric correction, metrics and datasets.

A plain library (no py_trees). ``perception.types`` holds the data that flows
out of it; the modules are named for the step they implement.
"""
