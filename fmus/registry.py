"""Built-in FMUs of cabin-cosim, resolved by the master through the ``cosim.fmus`` entry points.

Each function builds its FMU on first use (``cosim.fmubuild``, cached in ``~/.cache/cabin-cosim/fmus``)
and returns its path.
"""

from __future__ import annotations

from pathlib import Path

from cosim.fmubuild import ensure_fmu

FMUS_DIR = Path(__file__).resolve().parent

#: model name -> model directory (what ``cosim build`` knows by name)
MODEL_DIRS: dict[str, Path] = {
    "cabin_plant": FMUS_DIR / "cabin_plant",
    "oscillator": FMUS_DIR / "examples" / "oscillator",
}


def cabin_plant(fmi_version: str = "2.0") -> Path:
    """The chassis/cabin plant FMU (FMI "2.0" or "3.0")."""
    return ensure_fmu(MODEL_DIRS["cabin_plant"], fmi_version)


def oscillator(fmi_version: str = "2.0") -> Path:
    """The toolchain's example model (a damped oscillator), handy for smoke tests."""
    return ensure_fmu(MODEL_DIRS["oscillator"], fmi_version)
