"""cabin-cosim FMUs: the plant's C sources and table, the built-in FMU registry and `cosim build` (the toolchain is cosim.fmubuild)."""
