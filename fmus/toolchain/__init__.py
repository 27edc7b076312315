"""Our FMI 2.0 + 3.0 co-simulation toolchain: variable tables, generator, glue and build."""

from .build import ensure_fmu, fmu_path  # noqa: F401
