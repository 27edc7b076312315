"""Build the Model Exchange test FMUs: me_ball.c as FMI 2.0 / 3.0 ME, and a CasADi FMI 3.0 ME oscillator."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"

# name, causality, variability, type (2 / 3), start, initial, derivative-of
BALL_VARIABLES = [
    ("h", "output", "continuous", "real", 1.0, "exact", None),
    ("der(h)", "local", "continuous", "real", None, "calculated", "h"),
    ("v", "output", "continuous", "real", 0.0, "exact", None),
    ("der(v)", "local", "continuous", "real", None, "calculated", "v"),
    ("x", "output", "continuous", "real", 0.0, "exact", None),
    ("der(x)", "local", "continuous", "real", None, "calculated", "x"),
    ("ramp", "output", "continuous", "real", 0.0, "exact", None),
    ("der(ramp)", "local", "continuous", "real", None, "calculated", "ramp"),
    ("u", "input", "continuous", "real", 1.0, None, None),
    ("g", "parameter", "fixed", "real", 9.81, "exact", None),
    ("e", "parameter", "fixed", "real", 0.7, "exact", None),
    ("tau", "parameter", "fixed", "real", 0.1, "exact", None),
    ("t_switch", "parameter", "fixed", "real", 0.3337, "exact", None),
    ("level", "output", "discrete", "real", None, "calculated", None),
    ("t_bounce", "output", "discrete", "real", None, "calculated", None),
    ("t_event", "output", "discrete", "real", None, "calculated", None),
    ("bounces", "output", "discrete", "int", None, "calculated", None),
    ("step_every", "parameter", "fixed", "int", 0, "exact", None),
    ("step_events", "output", "discrete", "int", None, "calculated", None),
    ("z", "local", "continuous", "real", None, "calculated", None),
    ("boost", "input", "discrete", "int", 0, None, None),
]


def _attrs(name, causality, variability, initial):
    a = f'name="{name}" causality="{causality}" variability="{variability}"'
    return a + (f' initial="{initial}"' if initial else "")


def _md2(identifier: str) -> str:
    index = {v[0]: i + 1 for i, v in enumerate(BALL_VARIABLES)}
    rows = []
    for vr, (name, caus, var, typ, start, initial, der) in enumerate(BALL_VARIABLES):
        inner_attr = (f' start="{start}"' if start is not None else "") + (f' derivative="{index[der]}"' if der else "")
        tag = "Real" if typ == "real" else "Integer"
        rows.append(f'    <ScalarVariable {_attrs(name, caus, var, initial)} valueReference="{vr}">'
                    f'<{tag}{inner_attr}/></ScalarVariable>')
    outputs = "".join(f'<Unknown index="{index[v[0]]}"/>' for v in BALL_VARIABLES if v[1] == "output")
    derivs = "".join(f'<Unknown index="{index[v[0]]}"/>' for v in BALL_VARIABLES if v[6])
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{{me-ball-2}}" numberOfEventIndicators="1"
  generationTool="cabin-cosim tests">
  <ModelExchange modelIdentifier="{identifier}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure><Outputs>{outputs}</Outputs><Derivatives>{derivs}</Derivatives></ModelStructure>
</fmiModelDescription>
"""


def _md3(identifier: str) -> str:
    vrs = {v[0]: i for i, v in enumerate(BALL_VARIABLES)}
    rows = ['    <Float64 name="time" causality="independent" variability="continuous" valueReference="999"/>']
    for vr, (name, caus, var, typ, start, initial, der) in enumerate(BALL_VARIABLES):
        tag = "Float64" if typ == "real" else "Int32"
        extra = (f' start="{start}"' if start is not None else "") + (f' derivative="{vrs[der]}"' if der else "")
        rows.append(f'    <{tag} {_attrs(name, caus, var, initial)} valueReference="{vr}"{extra}/>')
    outputs = "".join(f'<Output valueReference="{vrs[v[0]]}"/>' for v in BALL_VARIABLES if v[1] == "output")
    derivs = "".join(f'<ContinuousStateDerivative valueReference="{vrs[v[0]]}"/>' for v in BALL_VARIABLES if v[6])
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{identifier}" instantiationToken="{{me-ball-3}}"
  generationTool="cabin-cosim tests">
  <ModelExchange modelIdentifier="{identifier}" needsCompletedIntegratorStep="true"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>{outputs}{derivs}<EventIndicator valueReference="{vrs['z']}"/></ModelStructure>
</fmiModelDescription>
"""


def build_ball(dest: Path, fmi_version: int) -> Path:
    """me_ball.c compiled with gcc into an FMI ``fmi_version`` Model Exchange FMU in ``dest``."""
    identifier = f"me_ball{fmi_version}"
    platform = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
    so = dest / f"{identifier}.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Wno-unused-parameter", f"-DFMI_VERSION={fmi_version}",
                    f"-I{HEADERS}", "-o", str(so), str(HERE / "me_ball.c"), "-lm"], check=True)
    fmu = dest / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _md2(identifier) if fmi_version == 2 else _md3(identifier))
        z.write(so, f"binaries/{platform}/{identifier}.so")
        z.write(HERE / "me_ball.c", "sources/me_ball.c")
    so.unlink()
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
