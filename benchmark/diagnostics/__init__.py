"""Diagnostics beside the pipeline: cost (perf), registration quality and reachability."""

# What the command line offers these diagnostics, here so that building its parser imports
# neither the simulator nor the compiled library: the library's transfers whose waypoints
# `reachability` checks, and the registrations `registration_quality` compares (its VARIANTS).
REACHABILITY_METHODS = ("tps-rpm", "tsm-rpm")
QUALITY_VARIANTS = ("default", "root-anchored", "plain", "cpd")
