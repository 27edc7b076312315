"""Reference results for the regression tests: small decimated CSVs in ``tests/data/reference/``.

One CSV per (scenario, configuration): the key signals of a run of the committed system file,
picked every 20 ms (50 Hz, plain subsampling, no filtering, so a fresh run subsampled the same way
is compared like with like). Long scenarios are cut to ``Scenario.test_stop_time`` so that the
regression tests stay short. Regenerate them **on purpose** only, after a deliberate change of a
model, the controller or a scenario, and say why in the commit message:

    python -m scenarios.references            # all cases
    python -m scenarios.references bump_20kmh # one scenario
    cosim report --update-references          # the same, through the CLI

``tests/test_scenario_regression.py`` compares fresh runs with these files using
``cosim.compare.assert_results_match`` and ``TUBE`` below.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import pandas as pd

from .definitions import Configuration, Scenario, case_name, cases

__all__ = ["REFERENCE_DIR", "REFERENCE_SIGNALS", "DECIMATION", "TUBE", "reference_path", "reference_stop_time",
           "subsample", "signals_for", "reference_frame", "update_references", "main"]

REFERENCE_DIR = Path(__file__).resolve().parents[1] / "tests" / "data" / "reference"
#: Keep every 20th 1 ms sample (50 Hz): enough to see any change of the dynamics, small files.
DECIMATION = 20
#: Stored signals per kind of scenario (the ones its claims rest on), to keep the files small.
REFERENCE_SIGNALS: dict[str, list[str]] = {
    "io": ["plant.cabin_accel_z", "plant.cabin_roll_accel", "plant.cabin_pitch_accel", "plant.cabin_heave",
           "plant.cabin_roll", "plant.cabin_pitch", "plant.actuator_force_fl", "controller.uC_heave",
           "controller.uC_roll", "controller.uC_pitch"],
    "bump": ["plant.cabin_accel_z", "plant.cabin_pitch_accel", "plant.cabin_heave", "plant.cabin_pitch",
             "plant.stroke_fl", "plant.stroke_rl", "plant.bumpstop_force_fl", "plant.actuator_force_fl"],
    "asphalt": ["plant.driver_accel_z", "plant.driver_accel_y", "plant.cabin_roll_accel", "plant.stroke_fl",
                "plant.actuator_force_fl"],
    "braking": ["plant.cabin_pitch", "plant.chassis_pitch", "plant.stroke_fl", "plant.stroke_rl",
                "plant.bumpstop_force_fl", "plant.actuator_force_fl"],
    "dlc": ["plant.cabin_roll", "plant.chassis_roll", "plant.stroke_fl", "plant.stroke_fr",
            "plant.actuator_force_fl"],
}


def signals_for(scenario: str) -> list[str]:
    for kind in ("io", "bump", "asphalt", "braking", "dlc"):
        if scenario.startswith(kind):
            return REFERENCE_SIGNALS[kind]
    raise KeyError(f"no reference signals for scenario {scenario!r}")


#: Tube for the regression comparison [assumption]: 2 % of each signal's range plus a small absolute floor,
#: time window 10 ms. Same inputs give bit-identical results on one machine; the tube absorbs compiler
#: and libm differences elsewhere, and still catches any real change of the dynamics.
TUBE = dict(value_margin=0.02, abs_margin=1e-6, time_margin=0.01, rel_time_margin=0.0)


def reference_path(scenario: str, configuration: str, directory: Path | None = None) -> Path:
    return (directory or REFERENCE_DIR) / f"{case_name(scenario, configuration)}_ref.csv"


def reference_stop_time(scenario: Scenario) -> float:
    return scenario.test_stop_time or scenario.duration


def subsample(df: pd.DataFrame, scenario: str) -> pd.DataFrame:
    """Every ``DECIMATION``-th row of a result (time index) and the scenario's signals, time as a column."""
    keep = [c for c in signals_for(scenario) if c in df.columns]
    small = df[keep].iloc[::DECIMATION]
    small = small.reset_index()
    small = small.rename(columns={small.columns[0]: "time"})
    return small


def reference_frame(scenario: Scenario, config: Configuration, out: Path) -> pd.DataFrame:
    """Run the case (cut to its test stop time) and return the subsampled frame."""
    from .report import run_case

    result = run_case(scenario, config, out, stop_time=reference_stop_time(scenario),
                      outputs=signals_for(scenario.name))
    if not result.complete:
        raise RuntimeError(f"{case_name(scenario.name, config.name)}: the run did not complete")
    return subsample(result.df, scenario.name)


def _write(frame: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    frame.to_csv(tmp, index=False, float_format="%.7g")
    tmp.replace(path)


def update_references(scenarios: list[str] | None = None, configurations: list[str] | None = None,
                      directory: Path | None = None, quiet: bool = False) -> list[Path]:
    """Regenerate the reference CSVs (and ``manifest.json`` with the FMU versions used)."""
    directory = Path(directory or REFERENCE_DIR)
    written = []
    manifest_path = directory / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    with tempfile.TemporaryDirectory(prefix="cosim-ref-") as tmp:
        selected = cases(scenarios, configurations)
        for i, (s, c) in enumerate(selected, start=1):
            if not quiet:
                print(f"[{i}/{len(selected)}] {case_name(s.name, c.name)}", file=sys.stderr, flush=True)
            from .report import run_case

            result = run_case(s, c, Path(tmp), stop_time=reference_stop_time(s), outputs=signals_for(s.name))
            frame = subsample(result.df, s.name)
            path = reference_path(s.name, c.name, directory)
            _write(frame, path)
            written.append(path)
            manifest[path.name] = {
                "system": f"scenarios/systems/{case_name(s.name, c.name)}.toml",
                "stop_time": reference_stop_time(s),
                "decimation": DECIMATION,
                "fmus": {n: comp.get("guid") for n, comp in result.meta.get("components", {}).items()},
            }
    manifest_path.parent.mkdir(parents=True, exist_ok=True)
    manifest_path.write_text(json.dumps(dict(sorted(manifest.items())), indent=2) + "\n")
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scenarios.references",
                                     description="Regenerate the regression reference results on purpose.")
    parser.add_argument("scenarios", nargs="*", help="scenario names (default: all)")
    parser.add_argument("--config", action="append", dest="configurations", help="only this configuration")
    parser.add_argument("--out", type=Path, default=REFERENCE_DIR)
    args = parser.parse_args(argv)
    written = update_references(args.scenarios or None, args.configurations, args.out)
    size = sum(p.stat().st_size for p in written)
    print(f"wrote {len(written)} reference files ({size / 1e6:.2f} MB) to {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
