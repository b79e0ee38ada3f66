"""Triangulation from two or more calibrated cameras, stereo checks, length-error evaluation.

No I/O, no global state.
"""
