"""Helpers to drive the cabin plant FMU directly (tests, examples): rest start, linearisation.

The FMU is driven through ``cosim.fmubuild.runner.FmuRunner``, i.e. cosim's own adapters.
"""

from __future__ import annotations

import numpy as np

from cosim.fmubuild.runner import FmuRunner
from fmus.registry import cabin_plant

CORNERS = ("fl", "fr", "rl", "rr")


def open_plant(configuration: int = 3, fmi_version: str = "2.0", *, hold_weight: bool = True,
               **params) -> FmuRunner:
    """Instantiate and initialise the plant; in the active configuration the actuator commands
    are set to the static corner loads (what the controller's feed-forward sends) unless
    ``hold_weight`` is False."""
    r = FmuRunner(cabin_plant(fmi_version))
    r.enter_init(configuration=configuration, **params)
    if configuration == 3 and hold_weight:
        f, b = r.get("static_load_front", "static_load_rear")
        r.set(force_cmd_fl=f, force_cmd_fr=f, force_cmd_rl=b, force_cmd_rr=b)
    r.exit_init()
    return r


def static_commands(r: FmuRunner) -> dict:
    f, b = r.get("static_load_front", "static_load_rear")
    return dict(force_cmd_fl=f, force_cmd_fr=f, force_cmd_rl=b, force_cmd_rr=b)


def fmu_state_matrix(r: FmuRunner, dt: float = 1e-3, eps: float = 1e-6) -> np.ndarray:
    """Discrete-time Jacobian of the FMU's state over one communication step dt, by central
    differences on the serialized FMU state around the current (equilibrium) point."""
    base = r.snapshot()
    x0 = FmuRunner.states_of(base)
    n = len(x0)
    Ad = np.zeros((n, n))
    for j in range(n):
        cols = []
        for sgn in (1.0, -1.0):
            x = x0.copy()
            x[j] += sgn * eps
            r.restore(FmuRunner.with_states(base, x))
            r.step(dt)
            cols.append(FmuRunner.states_of(r.snapshot()))
        Ad[:, j] = (cols[0] - cols[1]) / (2 * eps)
    r.restore(base)
    return Ad


def fmu_eigenvalues(r: FmuRunner, dt: float = 1e-3) -> np.ndarray:
    """Continuous-time eigenvalues s = log(lambda)/dt of the FMU's one-step map."""
    lam = np.linalg.eigvals(fmu_state_matrix(r, dt))
    return np.log(lam.astype(complex)) / dt
