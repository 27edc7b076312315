"""C sources and variable table of the controller FMU (built by cosim.fmubuild; see controller/README.md)."""
