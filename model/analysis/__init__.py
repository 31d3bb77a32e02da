"""Analyses of an identified model: linear-validity maps (sweep) and absorbed PTO power."""
