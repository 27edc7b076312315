"""Example models for the FMU toolchain (used by its tests and TOOLCHAIN.md)."""
