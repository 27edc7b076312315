"""Example models for the FMU toolchain (used by its tests and cosim/fmubuild/README.md)."""
