"""Entry point of the controller FMU for the master (``builtin:cabin_controller`` via ``cosim.fmus``)."""

from __future__ import annotations

from pathlib import Path

MODEL_DIR = Path(__file__).resolve().parent / "fmu"


def cabin_controller(fmi_version: str = "2.0") -> Path:
    """The modal cabin controller FMU (FMI "2.0" or "3.0"), built on first use and cached."""
    from cosim.fmubuild import ensure_fmu

    return ensure_fmu(MODEL_DIR, fmi_version)
