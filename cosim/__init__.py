"""cosim: a small, generic fixed-step co-simulation master for FMI 2.0 / 3.0 FMUs.

This package knows nothing about trucks: it runs any FMUs described in a TOML system file.
"""

__version__ = "0.1.0"
