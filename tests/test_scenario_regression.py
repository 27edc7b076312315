"""Regression: every scenario system file, run fresh, stays inside the tube around its reference.

The references in tests/data/reference/ are decimated runs of the committed system files
(scenarios/references.py). A failure means the plant, the controller, the master or a scenario changed
its dynamics. If the change is intended, regenerate them on purpose and say why in the commit:

    python -m scenarios.references        (or: cosim report --update-references)

The asphalt run is cut to Scenario.test_stop_time (8 s) to keep the test short; the other scenarios
run in full. About 40 s for all 26 cases.
"""

from __future__ import annotations

import pytest

from cosim.compare import assert_results_match
from scenarios.definitions import case_name, cases
from scenarios.references import TUBE, reference_path, reference_stop_time, signals_for, subsample
from scenarios.report import run_case

CASES = cases()


@pytest.mark.parametrize("scenario,config", CASES, ids=[case_name(s.name, c.name) for s, c in CASES])
def test_scenario_matches_reference(scenario, config, tmp_path):
    ref = reference_path(scenario.name, config.name)
    assert ref.exists(), (f"no reference {ref.name}; generate it with "
                          f"`python -m scenarios.references {scenario.name}`")
    result = run_case(scenario, config, tmp_path, stop_time=reference_stop_time(scenario),
                      outputs=signals_for(scenario.name))
    assert result.complete
    fresh = subsample(result.df, scenario.name)
    assert_results_match(fresh, ref, plot_dir=tmp_path / "plots", **TUBE)


def test_fmi3_variants_match_the_fmi2_reference(tmp_path):
    """The same case with both FMUs in their FMI 3.0 variant stays in the FMI 2.0 reference's tube."""
    import cosim
    from scenarios.definitions import SCENARIOS
    from scenarios.systems import system_path

    scenario = SCENARIOS["bump_20kmh"]
    system = cosim.load_system(system_path(scenario.name, "active_ds4000"))
    for name in system.spec.components:
        system.spec = system.spec.with_component(name, fmi_version="3.0")
    system.spec = system.spec.with_outputs(variables=signals_for(scenario.name))
    result = system.run(out=tmp_path)
    assert all(c["fmi_version"].startswith("3") for c in result.meta["components"].values())
    assert_results_match(subsample(result.df, scenario.name), reference_path(scenario.name, "active_ds4000"),
                         **TUBE)


def test_cosim_compare_cli_on_a_fresh_run(tmp_path):
    """The same check as a user would run it: `cosim run` then `cosim compare` against the reference."""
    import subprocess
    import sys

    import pandas as pd

    from scenarios.systems import system_path

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(system_path("braking_85kmh", "air")),
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    fresh = subsample(pd.read_csv(out / "result.csv").set_index("time"), "braking_85kmh")
    fresh.to_csv(tmp_path / "fresh.csv", index=False)
    args = [f"--{k.replace('_', '-')}={v}" for k, v in TUBE.items()]
    proc = subprocess.run([sys.executable, "-m", "cosim", "compare", str(tmp_path / "fresh.csv"),
                           str(reference_path("braking_85kmh", "air")), *args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
