"""Diagnostics beside the pipeline: cost (perf), registration quality and reachability."""
