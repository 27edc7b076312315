"""Paper scenarios for cabin-cosim: road and manoeuvre generators, ISO 2631-1 comfort, metrics.

Submodules: ``road`` (trapezoid bump, ISO 8608 two-track road, input CSV), ``manoeuvres`` (braking,
lane changes), ``comfort`` (weightings, RCI, VDV, MTVV, PSD) and ``metrics`` (one result table to a
row of numbers). Import them directly, e.g. ``from scenarios.comfort import rci``.
"""

__all__ = ["road", "manoeuvres", "comfort", "metrics"]
