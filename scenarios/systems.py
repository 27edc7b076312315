"""Write the paper's scenarios as system files that ``cosim run`` executes, with their input CSVs.

One TOML per (scenario, configuration) and one input CSV per scenario, in ``scenarios/systems/``:

    cosim run scenarios/systems/bump_20kmh_active_ds4000.toml

The files are generated from ``scenarios.definitions`` and committed; regenerate them after a change
of the definitions with ``python -m scenarios.systems`` (``--check`` only verifies they are current,
which a test does too). Inputs are written sparsely: piecewise-linear signals (bump, braking) keep
only their knots, which the master's linear interpolation reproduces exactly on its 1 ms grid;
smooth or random signals are sampled at the scenario's ``input_interval``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .definitions import STEP, Configuration, Scenario, ScenarioInputs, case_name, cases

__all__ = ["SYSTEMS_DIR", "PLANT_TO_CONTROLLER", "CONTROLLER_TO_PLANT", "PlantSwap", "sparse_indices",
           "system_toml", "write_inputs", "write_systems", "write_swapped_systems", "system_path", "main"]

SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"

CORNERS = ("fl", "fr", "rl", "rr")
#: Plant outputs the controller reads (same names on both sides; controller/README.md).
PLANT_TO_CONTROLLER = (
    [f"stroke_{c}" for c in CORNERS]
    + [f"stroke_rate_{c}" for c in CORNERS]
    + ["cabin_heave_velocity", "cabin_roll_rate", "cabin_pitch_rate", "chassis_accel_x", "chassis_accel_y"]
)
CONTROLLER_TO_PLANT = [f"force_cmd_{c}" for c in CORNERS]
OUTPUTS_PASSIVE = ["plant.*"]
OUTPUTS_ACTIVE = ["plant.*", "controller.force_cmd_*", "controller.uC_*", "controller.uA_*"]


def system_path(scenario: str, configuration: str, directory: Path | None = None) -> Path:
    return (directory or SYSTEMS_DIR) / f"{case_name(scenario, configuration)}.toml"


def inputs_csv_name(scenario: str) -> str:
    return f"{scenario}_inputs.csv"


def test_inputs_csv_name(scenario: str) -> str:
    return f"{scenario}_test_inputs.csv"


# ---------------------------------------------------------------------------------------------------
# Sparse input tables
# ---------------------------------------------------------------------------------------------------


def sparse_indices(t: np.ndarray, columns: list[np.ndarray], interval: float | None,
                   knot_threshold: float | None = 1e-9) -> np.ndarray:
    """Samples to keep: both ends, every ``interval`` seconds (if given) and every knot.

    A knot is a sample where the second difference of a column exceeds ``knot_threshold`` times the
    column's largest magnitude (None: no knots). With the default 1e-9 a piecewise-linear signal
    keeps exactly the samples linear interpolation needs; a smooth signal sampled every
    ``interval`` keeps its kinks (the start and end of a sine lane change) with a larger threshold.
    """
    n = t.size
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    if interval is not None:
        keep[::max(int(round(interval / STEP)), 1)] = True
    if knot_threshold is not None and n > 2:
        for y in columns:
            scale = float(np.max(np.abs(y))) if y.size else 0.0
            if scale > 0:
                keep[1:-1] |= np.abs(np.diff(y, 2)) > knot_threshold * scale
    return np.flatnonzero(keep)


def _format(value: float, exact: bool) -> str:
    return repr(float(value)) if exact else f"{value:.7g}"


def _time(t: float) -> str:
    """Time stamps of the 1 ms grid without the round-off of n * dt (5.108, not 5.1080000000000005)."""
    return repr(round(float(t), 9))


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w", newline="\n", encoding="utf-8") as fh:
        fh.write(text)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_inputs(scenario: Scenario, directory: Path, inputs: ScenarioInputs | None = None) -> list[Path]:
    """Write the scenario's input CSV(s); returns the files written. Checks the sparse table.

    Raises ``ValueError`` if the master's linear interpolation of the sparse table misses the 1 ms
    signal by more than the scenario's ``input_tolerance`` (the knots-only tables must be exact).
    """
    inputs = inputs or scenario.inputs()
    written: list[Path] = []
    if inputs.plant:
        t = inputs.time
        names = list(inputs.plant)
        cols = [np.asarray(inputs.plant[n], dtype=float) for n in names]
        idx = sparse_indices(t, cols, scenario.input_interval, scenario.knot_threshold)
        worst = 0.0
        for y in cols:
            worst = max(worst, float(np.max(np.abs(np.interp(t, t[idx], y[idx]) - y))))
        if worst > scenario.input_tolerance:
            raise ValueError(f"{scenario.name}: the sparse input table misses the signal by {worst:.3g} "
                             f"(tolerance {scenario.input_tolerance:g}); refine input_interval")
        exact = scenario.input_interval is None
        lines = [",".join(["time", *names])]
        for i in idx:
            lines.append(",".join([_time(t[i])] + [_format(y[i], exact) for y in cols]))
        path = directory / inputs_csv_name(scenario.name)
        _write_atomic(path, "\n".join(lines) + "\n")
        written.append(path)
    if inputs.controller:
        assert inputs.controller_times is not None
        names = list(inputs.controller)
        lines = [",".join(["time", *names])]
        for i, ti in enumerate(inputs.controller_times):
            lines.append(",".join([_time(ti)] + [repr(float(inputs.controller[n][i])) for n in names]))
        path = directory / test_inputs_csv_name(scenario.name)
        _write_atomic(path, "\n".join(lines) + "\n")
        written.append(path)
    return written


# ---------------------------------------------------------------------------------------------------
# System files
# ---------------------------------------------------------------------------------------------------


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _inline(d: dict[str, object]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in d.items()) + " }"


def _quote_list(items: list[str]) -> str:
    return "[" + ", ".join(f'"{i}"' for i in items) + "]"


@dataclass(frozen=True)
class PlantSwap:
    """Another tool's plant FMU in place of ours (``cosim scenario --plant``): the plant component only.

    Everything else of a case (controller, connections, inputs, recorded columns) stays as it is;
    the mapping makes the FMU answer to the interface names. ``controller`` holds controller
    parameters that follow from the plant (``carry_static_weight`` from the mapping's properties).
    """

    fmu: Path
    mapping: Path | None = None
    solver: str | None = None
    solver_step: float | None = None
    tolerance: float | None = None
    isolate: bool = False
    controller: dict[str, object] = field(default_factory=dict)
    interface: str = "cabin_plant"
    names: tuple[str, ...] = ()        # the interface names the plant has (through its mapping)

    @property
    def label(self) -> str:
        return self.fmu.stem

    def component_lines(self) -> list[str]:
        lines = ["[components.plant]", f"fmu = {_toml_value(str(self.fmu))}"]
        lines.append(f"mapping = {_toml_value(str(self.mapping))}" if self.mapping else
                     f"mapping = {{ interface = {_toml_value(self.interface)} }}")   # interface names, units, guards
        for key in ("solver", "solver_step", "tolerance"):
            if getattr(self, key) is not None:
                lines.append(f"{key} = {_toml_value(getattr(self, key))}")
        if self.isolate:
            lines.append("isolate = true")
        return lines


def system_toml(scenario: Scenario, config: Configuration, inputs: ScenarioInputs, plant: PlantSwap | None = None,
                inputs_dir: Path | None = None) -> str:
    """The system file text of one case (deterministic, so regenerated files diff cleanly).

    With ``plant`` the plant component is that FMU (``cosim scenario --plant``) and the input CSVs
    are referenced in ``inputs_dir`` (absolute), so the file can live anywhere.
    """
    lines = [
        f"# {scenario.title}: {config.label}" + (f", plant {plant.fmu.name} (cosim scenario --plant)" if plant else ""),
        f"# Paper: Evers et al., ACC 2009, {scenario.paper}. Generated by `python -m scenarios.systems`",
        "# from scenarios/definitions.py; edit that file, not this one.",
    ]
    for a in scenario.assumptions:
        lines.append(f"# [assumption] {a}")
    lines += [
        f"# Run: cosim run scenarios/systems/{case_name(scenario.name, config.name)}.toml",
        "",
        "[experiment]",
        "start = 0.0",
        f"stop = {scenario.duration!r}",
        f"step = {STEP!r}",
        'algorithm = "gauss-seidel"',
    ]
    if config.controlled:
        # controller first: it samples the plant at t_k and its command is applied over [t_k, t_k+1)
        # without an extra delay (controller/README.md, "Timing")
        lines.append('order = ["controller", "plant"]')
    else:
        lines.append('order = ["plant"]')
    if plant is None:
        lines += ["", "[components.plant]", 'fmu = "builtin:cabin_plant"',
                  f"parameters = {_inline(config.plant_parameters)}"]
    else:
        lines += ["", *plant.component_lines()]
    if config.controlled:
        controller = {**config.controller_parameters, **(plant.controller if plant else {})}
        lines += ["", "[components.controller]", 'fmu = "builtin:cabin_controller"',
                  f"parameters = {_inline(controller)}"]
        for name in PLANT_TO_CONTROLLER:
            lines += ["", "[[connections]]", f'from = "plant.{name}"', f'to = "controller.{name}"']
        for name in CONTROLLER_TO_PLANT:
            lines += ["", "[[connections]]", f'from = "controller.{name}"', f'to = "plant.{name}"']
    if inputs.plant:
        csv = inputs_csv_name(scenario.name) if inputs_dir is None else str(inputs_dir / inputs_csv_name(scenario.name))
        lines += ["", "[[inputs]]", f"file = {_toml_value(csv)}", 'interpolation = "linear"', "[inputs.map]"]
        lines += [f'{n} = "plant.{n}"' for n in inputs.plant]
    if inputs.controller:
        if not config.controlled:
            raise ValueError(f"{scenario.name}: controller test inputs need a controlled configuration, "
                             f"not {config.name}")
        csv = test_inputs_csv_name(scenario.name) if inputs_dir is None \
            else str(inputs_dir / test_inputs_csv_name(scenario.name))
        lines += ["", "[[inputs]]", f"file = {_toml_value(csv)}", 'interpolation = "hold"', "[inputs.map]"]
        lines += [f'{n} = "controller.{n}"' for n in inputs.controller]
    lines += ["", "[outputs]",
              f"variables = {_quote_list(OUTPUTS_ACTIVE if config.controlled else OUTPUTS_PASSIVE)}", ""]
    return "\n".join(lines)


def write_systems(directory: Path | None = None, scenarios: list[str] | None = None) -> list[Path]:
    """Generate every system file and input CSV (or those of ``scenarios``) into ``directory``."""
    directory = Path(directory or SYSTEMS_DIR)
    written: list[Path] = []
    done: set[str] = set()
    for scenario, config in cases(scenarios):
        if scenario.name not in done:
            inputs = scenario.inputs()
            written += write_inputs(scenario, directory, inputs)
            done.add(scenario.name)
        path = system_path(scenario.name, config.name, directory)
        _write_atomic(path, system_toml(scenario, config, inputs))
        written.append(path)
    return written


def write_swapped_systems(directory: Path, selected: list[tuple[Scenario, Configuration]], plant: PlantSwap) -> Path:
    """System files of ``selected`` with ``plant`` in place of ours, into ``directory`` (inputs stay in SYSTEMS_DIR)."""
    directory.mkdir(parents=True, exist_ok=True)
    for scenario, config in selected:
        path = system_path(scenario.name, config.name, directory)
        _write_atomic(path, system_toml(scenario, config, scenario.inputs(), plant=plant, inputs_dir=SYSTEMS_DIR))
    return directory


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scenarios.systems",
                                     description="Regenerate the scenario system files and input CSVs.")
    parser.add_argument("--out", type=Path, default=SYSTEMS_DIR, help=f"directory (default {SYSTEMS_DIR})")
    parser.add_argument("--check", action="store_true",
                        help="only check that the committed files equal freshly generated ones")
    parser.add_argument("scenarios", nargs="*", help="scenario names (default: all)")
    args = parser.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = write_systems(Path(tmp), args.scenarios or None)
            stale = [p.name for p in fresh
                     if not (args.out / p.name).exists() or (args.out / p.name).read_bytes() != p.read_bytes()]
        if stale:
            print(f"{len(stale)} file(s) out of date in {args.out}: {', '.join(stale)}; "
                  "run `python -m scenarios.systems`", file=sys.stderr)
            return 1
        print(f"{len(fresh)} files up to date in {args.out}")
        return 0
    written = write_systems(args.out, args.scenarios or None)
    size = sum(p.stat().st_size for p in written)
    print(f"wrote {len(written)} files ({size / 1e6:.2f} MB) to {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
