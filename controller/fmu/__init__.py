"""C sources and variable table of the controller FMU (built by fmus.toolchain; see controller/README.md)."""
