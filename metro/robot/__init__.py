"""Verified-transform export/import for the robot runtime."""
