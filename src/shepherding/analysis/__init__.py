"""Analysis of results stores: the paper's published numbers, thresholds, calibration distances.

Nothing here runs a simulation; every function reads stored runs (pandas DataFrames).
"""
