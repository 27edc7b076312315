"""Example system files for the controller (data only)."""
