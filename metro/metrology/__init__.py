"""Deviation statistics, tolerances and decision rules, uncertainty. No I/O."""
