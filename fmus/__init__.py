"""cabin-cosim FMUs: C model sources, the FMI 2/3 toolchain and the built-in FMU registry."""
