"""Build the Model Exchange test FMUs: me_ball/ (cosim.fmubuild) as FMI 2.0 / 3.0 ME, and a CasADi FMI 3.0 ME oscillator."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import fmpy

from cosim.fmubuild import ensure_fmu

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"


def build_ball(dest: Path, fmi_version: int) -> Path:
    """tests/fmus/me_ball built by the one toolchain as an FMI ``fmi_version`` Model Exchange FMU, copied to ``dest``."""
    fmu = dest / f"me_ball{fmi_version}.fmu"
    shutil.copyfile(ensure_fmu(HERE / "me_ball", f"{fmi_version}.0"), fmu)
    return fmu


def build_casadi_oscillator(dest: Path) -> Path:
    """A damped oscillator x'' = -k x - c x' + u exported by CasADi's DaeBuilder as FMI 3.0 ME."""
    import casadi as ca

    cwd = os.getcwd()
    os.chdir(dest)
    try:
        d = ca.DaeBuilder("casadi_osc")
        x = d.add("x", "output", dict(start=1.0, initial="exact"))
        v = d.add("v", "output", dict(start=0.0, initial="exact"))
        u = d.add("u", "input", dict(start=0.0))
        k = d.add("k", "parameter", "tunable", dict(start=4.0))
        c = d.add("c", "parameter", "tunable", dict(start=0.2))
        d.eq(d.der(x), v)
        d.eq(d.der(v), -k * x - c * v + u)
        files = d.export_fmu(dict(no_warning=True))
        files = d.compile_fmu(files, dict(include_dirs=[str(HEADERS)]))
        return dest / d.pack_fmu(files, dict())
    finally:
        os.chdir(cwd)
