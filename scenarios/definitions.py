"""The paper's evaluation (Evers et al., ACC 2009, §V) as data: scenarios, configurations, inputs.

A **scenario** is one test of the paper (I/O step test, bump, asphalt, braking, lane change); a
**configuration** is one cabin suspension it is run with (steel, air, active d_s = 0, active
d_s = 4000). ``scenarios.systems`` turns each (scenario, configuration) pair into a system file that
``cosim run`` executes; ``scenarios.report`` runs them and checks the paper's claims.

Every number that the paper does not give is marked ``[assumption]`` with its reason, as in
docs/assumptions.md. Nothing here is tuned to hit a result.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from . import manoeuvres, road

__all__ = [
    "STEP",
    "Configuration",
    "CONFIGURATIONS",
    "ScenarioInputs",
    "Scenario",
    "SCENARIOS",
    "PLANT_CONFIGURATION_PARAMETER",
    "get_scenario",
    "get_configuration",
    "cases",
    "CAB_MODELS",
    "ASPHALT_SEEDS",
    "MIN_REALISATIONS",
    "realisations",
    "base_scenario",
    "seed_of",
]

#: Communication step and controller sample time, 1 ms (docs/assumptions.md §8: actuator lag 15.9 ms and the
#: 10 Hz feed-forward low-pass need <= 1 ms; the comfort channel is then logged at 1 kHz).
STEP = 1e-3

#: The plant parameter that selects the suspension (fmus/cabin_plant/variables.py): 1 steel, 2 air,
#: 3 active (springs unloaded at nominal height, actuators carry the weight: docs/assumptions.md §1.4 option (a)).
PLANT_CONFIGURATION_PARAMETER = "configuration"
PLANT_STEEL, PLANT_AIR, PLANT_ACTIVE = 1, 2, 3
#: The plant's corner damper of the active configuration (d_s in Table I).
PLANT_ACTIVE_DAMPING_PARAMETER = "active_damper_rate"

#: Cab models the report can run, as plant parameters added to every configuration: the paper's rigid
#: cab (Assumption 1; the plant's defaults) and a cab that twists (docs/assumptions.md §5, cab warp).
CAB_MODELS: dict[str, dict[str, object]] = {"rigid": {}, "warp": {"cab_warp": True}}


# ---------------------------------------------------------------------------------------------------
# Configurations
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Configuration:
    """One cabin suspension. ``controlled`` configurations get the controller FMU in the loop."""

    name: str
    label: str
    plant_parameters: dict[str, object]
    controlled: bool
    controller_parameters: dict[str, object] = field(default_factory=dict)
    line_style: str = "-"
    color: str = "k"


def _active(d_s: float, style: str, color: str) -> Configuration:
    return Configuration(
        name=f"active_ds{int(d_s)}",
        label=f"active, d_s = {int(d_s)} N s/m",
        plant_parameters={PLANT_CONFIGURATION_PARAMETER: PLANT_ACTIVE, PLANT_ACTIVE_DAMPING_PARAMETER: float(d_s)},
        controlled=True,
        # The controller's d_s only matters with compensate_damping (off, as in the paper); it is set
        # anyway so that its parameters describe the plant it drives.
        controller_parameters={"sample_time": STEP, "d_s": float(d_s)},
        line_style=style,
        color=color,
    )


CONFIGURATIONS: dict[str, Configuration] = {
    c.name: c
    for c in (
        Configuration("steel", "passive steel springs", {PLANT_CONFIGURATION_PARAMETER: PLANT_STEEL}, False,
                      line_style=":", color="tab:gray"),
        Configuration("air", "passive air springs", {PLANT_CONFIGURATION_PARAMETER: PLANT_AIR}, False,
                      line_style="--", color="tab:blue"),
        _active(0.0, "-.", "tab:orange"),
        _active(4000.0, "-", "tab:red"),
    )
}

PASSIVE_AND_ACTIVE = ("steel", "air", "active_ds0", "active_ds4000")


# ---------------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------------


@dataclass
class ScenarioInputs:
    """What drives a scenario: tables sampled every ``STEP`` on ``time``.

    ``plant`` columns go to plant inputs of the same name (road heights, manoeuvre accelerations) and
    are linearly interpolated by the master; ``controller`` columns (the I/O test's modal test inputs)
    are piecewise constant and given only at their change times (``hold`` interpolation).
    """

    time: np.ndarray
    plant: dict[str, np.ndarray] = field(default_factory=dict)
    controller_times: np.ndarray | None = None
    controller: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """One test of the paper's §V.

    ``window`` is the evaluation window (s) of the comfort metrics; ``input_interval`` the sampling of
    the committed input CSV (None: keep only the knots of a piecewise-linear input, which the master's
    linear interpolation reproduces exactly), ``knot_threshold`` what counts as a knot and
    ``input_tolerance`` the largest interpolation error allowed (``scenarios.systems.sparse_indices``);
    ``test_stop_time`` shortens the regression test run.
    """

    name: str
    title: str
    paper: str
    duration: float
    configurations: tuple[str, ...]
    make_inputs: Callable[[], ScenarioInputs]
    window: tuple[float, float]
    input_interval: float | None = None
    input_tolerance: float = 1e-9
    knot_threshold: float | None = 1e-9
    test_stop_time: float | None = None
    assumptions: tuple[str, ...] = ()
    events: dict[str, float] = field(default_factory=dict)

    def inputs(self) -> ScenarioInputs:
        return self.make_inputs()


def _grid(duration: float) -> np.ndarray:
    return road.time_grid(duration, STEP)


# ---- I/O step test -------------------------------------------------------------------------------

IO_STEP_TIMES = (10.0, 15.0, 20.0)   # [paper §V-A] steps in u^C_z, u^C_phi, u^C_theta
IO_DURATION = 25.0                   # [assumption] 5 s after the last step, like the step spacing


def _io_inputs(force: float, moment: float) -> Callable[[], ScenarioInputs]:
    def make() -> ScenarioInputs:
        t = _grid(IO_DURATION)
        times = np.array([0.0, *IO_STEP_TIMES])
        return ScenarioInputs(
            time=t,
            controller_times=times,
            controller={
                "test_force_heave": np.array([0.0, force, force, force]),
                "test_moment_roll": np.array([0.0, 0.0, moment, moment]),
                "test_moment_pitch": np.array([0.0, 0.0, 0.0, moment]),
            },
        )

    return make


# ---- bump ------------------------------------------------------------------------------------------

BUMP_T_FRONT = 5.0          # [assumption] front axle meets the bump at 5 s (paper's spikes at 5.2/5.4 s)
BUMP_DURATION = 12.0        # [assumption] the rear axle leaves the bump before 6 s; 6 s to settle


def _bump_inputs(speed_kmh: float) -> Callable[[], ScenarioInputs]:
    def make() -> ScenarioInputs:
        wheels = road.bump_wheel_heights(speed_kmh / 3.6, duration=BUMP_DURATION, dt=STEP, t_front=BUMP_T_FRONT)
        return ScenarioInputs(time=wheels.time, plant=dict(zip(road.WHEEL_COLUMNS, wheels.as_array().T, strict=True)))

    return make


def _bump_window(speed_kmh: float) -> tuple[float, float]:
    """docs/assumptions.md §2.5: from 1 s before the front axle meets the bump to 5 s after the rear axle leaves."""
    v = speed_kmh / 3.6
    return (BUMP_T_FRONT - 1.0, BUMP_T_FRONT + (road.DEFAULT_WHEELBASE + 1.4) / v + 5.0)


def _bump_events(speed_kmh: float) -> dict[str, float]:
    v = speed_kmh / 3.6
    return {"front axle on bump": BUMP_T_FRONT, "rear axle on bump": BUMP_T_FRONT + road.DEFAULT_WHEELBASE / v}


# ---- asphalt ---------------------------------------------------------------------------------------

ASPHALT_SPEED = 85.0 / 3.6   # [paper §V-C]
ASPHALT_RUN_IN = 5.0         # [assumption] discarded: weighting filters and levelling settle (docs/assumptions.md §2.3)
ASPHALT_DURATION = 35.0      # [assumption] 30 s evaluated: 0.1 Hz PSD resolution with 10 s segments, 3x averaged
ASPHALT_SEED = 8608          # [assumption] fixed seed: the measured profile of the paper is not published
#: [assumption] road realisations a claim on the random road is graded over (mean, spread shown): the
#: main seed and four more; one realisation must not decide a claim (docs/assumptions.md §7).
ASPHALT_SEEDS = tuple(ASPHALT_SEED + k for k in range(5))
MIN_REALISATIONS = 5


def _asphalt_inputs(seed: int = ASPHALT_SEED) -> ScenarioInputs:
    # [assumption: docs/assumptions.md §3.2] "reasonably smooth asphalt" = ISO 8608 class A, w = 2, two tracks
    # 2.0 m apart with isotropic coherence, rear axle 3.6 m behind the front.
    wheels = road.iso8608_wheel_heights(ASPHALT_SPEED, duration=ASPHALT_DURATION, dt=STEP, road_class="A",
                                        seed=seed)
    return ScenarioInputs(time=wheels.time, plant=dict(zip(road.WHEEL_COLUMNS, wheels.as_array().T, strict=True)))


# ---- emergency braking -----------------------------------------------------------------------------

BRAKING_DURATION = 15.0


def _braking_inputs() -> ScenarioInputs:
    # [paper §V-D] 85 km/h, brakes fully applied at t = 5 s, mean ~5 m/s^2; ramp and abrupt stop are
    # [assumption: docs/assumptions.md §4.3] (see manoeuvres.emergency_braking).
    m = manoeuvres.emergency_braking(duration=BRAKING_DURATION, dt=STEP)
    return ScenarioInputs(time=m.time, plant={"manoeuvre_ax": m.accel_x})


def _braking_events() -> dict[str, float]:
    m = manoeuvres.emergency_braking(duration=BRAKING_DURATION, dt=STEP)
    stopped = m.time[np.flatnonzero(m.speed <= 0.0)[0]]
    return {"brakes applied": 5.0, "standstill": float(stopped)}


# ---- double lane change ----------------------------------------------------------------------------

DLC_SINE_DURATION = 20.0


def _dlc_sine_inputs() -> ScenarioInputs:
    # [assumption: docs/assumptions.md §4.2] two mirrored one-period sine lane changes, 2 m/s^2, 3.5 m, 1.5 s hold.
    m = manoeuvres.double_lane_change_sine(duration=DLC_SINE_DURATION, dt=STEP)
    return ScenarioInputs(time=m.time, plant={"manoeuvre_ay": m.accel_y})


def _dlc_iso_duration() -> float:
    return float(manoeuvres.double_lane_change_iso3888(dt=STEP).time[-1])


def _dlc_iso_inputs() -> ScenarioInputs:
    # [assumption: docs/assumptions.md §4.2] the ISO 3888-1 course at 32 km/h (peaks 2.0 and 2.9 m/s^2).
    m = manoeuvres.double_lane_change_iso3888(dt=STEP)
    return ScenarioInputs(time=m.time, plant={"manoeuvre_ay": m.accel_y})


# ---------------------------------------------------------------------------------------------------
# The scenario table
# ---------------------------------------------------------------------------------------------------

IO_SMALL = (1000.0, 1000.0)   # [assumption: docs/assumptions.md §7 item 1] 1 kN / 1 kN m
IO_LARGE = (5000.0, 5000.0)   # [assumption: docs/assumptions.md §7 item 1] 5 kN / 5 kN m

_IO_ASSUMPTIONS = (
    "step amplitudes not given in the paper: small 1 kN / 1 kN m, large 5 kN / 5 kN m (docs/assumptions.md §7)",
    "steps are held (not pulses): the integral action levels them out, which is what Fig. 2 shows",
    "vehicle at standstill on a flat road: no road or manoeuvre input",
    "the paper shows d_s = 4000; d_s = 0 is added to show where the heave -> pitch leakage comes from "
    "(the uncompensated off-diagonal damper term, docs/assumptions.md §1.5 item 4)",
)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "io_small", "I/O step test, small steps (1 kN, 1 kN m)", "§V-A, Fig. 2a", IO_DURATION,
            ("active_ds4000", "active_ds0"), _io_inputs(*IO_SMALL), (5.0, IO_DURATION),
            assumptions=_IO_ASSUMPTIONS,
            events={"heave step": 10.0, "roll step": 15.0, "pitch step": 20.0},
        ),
        Scenario(
            "io_large", "I/O step test, large steps (5 kN, 5 kN m)", "§V-A, Fig. 2b", IO_DURATION,
            ("active_ds4000", "active_ds0"), _io_inputs(*IO_LARGE), (5.0, IO_DURATION),
            assumptions=_IO_ASSUMPTIONS,
            events={"heave step": 10.0, "roll step": 15.0, "pitch step": 20.0},
        ),
        Scenario(
            "bump_20kmh", "Symmetric trapezoid bump at 20 km/h", "§V-B, Figs. 3-4", BUMP_DURATION,
            PASSIVE_AND_ACTIVE, _bump_inputs(20.0), _bump_window(20.0),
            assumptions=(
                "bump 1.4 m long, 6 cm high, 0.6 m ramps, same left and right [paper]",
                "front axle meets the bump at t = 5 s; rear axle 3.6 m behind (docs/assumptions.md §3.5, §5)",
                "no tyre enveloping filter (contact_patch = 0)",
                "RCI window: 1 s before the front axle meets the bump to 5 s after the rear axle leaves it",
            ),
            events=_bump_events(20.0),
        ),
        Scenario(
            "bump_30kmh", "Symmetric trapezoid bump at 30 km/h", "§V-B (text)", BUMP_DURATION,
            PASSIVE_AND_ACTIVE, _bump_inputs(30.0), _bump_window(30.0),
            assumptions=(
                "same bump and timing as bump_20kmh, at 30 km/h",
            ),
            events=_bump_events(30.0),
        ),
        Scenario(
            "asphalt_85kmh", "Smooth asphalt at 85 km/h (ISO 8608 class A)", "§V-C, Figs. 5-6", ASPHALT_DURATION,
            PASSIVE_AND_ACTIVE, lambda: _asphalt_inputs(ASPHALT_SEED), (ASPHALT_RUN_IN, ASPHALT_DURATION),
            input_interval=2e-3, input_tolerance=math.inf, knot_threshold=None, test_stop_time=8.0,
            assumptions=(
                "measured profile not published: ISO 8608 class A, G_d(n0) = 16e-6 m^3, w = 2 (docs/assumptions.md §3.2)",
                "two tracks 2.0 m apart, isotropic left/right coherence x K1(x) (docs/assumptions.md §3.4)",
                f"rear axle 3.6 m behind the front axle; seed {ASPHALT_SEED}",
                "input CSV sampled at 500 Hz (linear interpolation by the master; shortest wavelength passes at 67 Hz)",
                "first 5 s discarded (filters and levelling), 30 s evaluated",
            ),
        ),
        Scenario(
            "braking_85kmh", "Emergency braking from 85 km/h", "§V-D, Fig. 7", BRAKING_DURATION,
            PASSIVE_AND_ACTIVE, _braking_inputs, (4.0, BRAKING_DURATION),
            assumptions=(
                "brakes applied at t = 5 s, 0.4 s build-up to 5.5 m/s^2, mean 5 m/s^2 (docs/assumptions.md §4.3)",
                "the deceleration drops abruptly at standstill (t = 9.72 s), which excites the rock-back",
                "flat road",
            ),
            events=_braking_events(),
        ),
        Scenario(
            "dlc_sine_85kmh", "Double lane change, sine-acceleration variant at 85 km/h", "§V-E, Fig. 8",
            DLC_SINE_DURATION, PASSIVE_AND_ACTIVE, _dlc_sine_inputs, (4.0, DLC_SINE_DURATION),
            input_interval=1e-2, input_tolerance=1e-3, knot_threshold=1e-4,
            assumptions=(
                "two mirrored one-period sine lane changes, a_y,max = 2 m/s^2, 3.5 m offset, 1.5 s hold "
                "(docs/assumptions.md §4.2)",
                "lateral acceleration imposed on the chassis at the cabin mounts; flat road",
            ),
            events={"lane change out": 5.0, "lane change back": 5.0 + math.sqrt(2 * math.pi * 3.5 / 2.0) + 1.5},
        ),
        Scenario(
            "dlc_iso3888_32kmh", "Double lane change, ISO 3888-1 geometry at 32 km/h", "§V-E (variant)",
            _dlc_iso_duration(), PASSIVE_AND_ACTIVE, _dlc_iso_inputs, (4.0, _dlc_iso_duration()),
            input_interval=1e-2, input_tolerance=1e-3, knot_threshold=1e-4,
            assumptions=(
                "ISO 3888-1 course at 32 km/h, sine-acceleration transitions: 2.0 m/s^2 out, 2.9 m/s^2 back "
                "(docs/assumptions.md §4.2)",
                "lateral acceleration imposed on the chassis at the cabin mounts; flat road",
            ),
        ),
    )
}


def get_scenario(name: str) -> Scenario:
    """A scenario by name, with a close-match hint when the name is unknown."""
    try:
        return SCENARIOS[name]
    except KeyError:
        import difflib

        near = difflib.get_close_matches(name, list(SCENARIOS), n=1)
        raise KeyError(f"unknown scenario {name!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                       + f" (known: {', '.join(SCENARIOS)})") from None


def get_configuration(name: str) -> Configuration:
    try:
        return CONFIGURATIONS[name]
    except KeyError:
        import difflib

        near = difflib.get_close_matches(name, list(CONFIGURATIONS), n=1)
        raise KeyError(f"unknown configuration {name!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                       + f" (known: {', '.join(CONFIGURATIONS)})") from None


#: Scenarios on a random road and the seeds of their realisations (the first is the scenario itself).
STOCHASTIC: dict[str, tuple[int, ...]] = {"asphalt_85kmh": ASPHALT_SEEDS}
_SEED_SUFFIX = "_seed"


def realisations(name: str, count: int | None = None) -> list[Scenario]:
    """The scenario and its other road realisations (``<name>_seed<N>``), ``count`` in all (default: all).

    A deterministic scenario has one. The others differ only in the road seed: same class, speed,
    coherence, window and assumptions (the seed named in them).
    """
    main = get_scenario(name)
    seeds = STOCHASTIC.get(name, ())[: count if count is not None else None]
    out = [main]
    for seed in seeds[1:]:
        text = tuple(a.replace(f"seed {seeds[0]}", f"seed {seed}") for a in main.assumptions)
        out.append(replace(main, name=f"{name}{_SEED_SUFFIX}{seed}", assumptions=text,
                           make_inputs=functools.partial(_asphalt_inputs, seed)))
    return out


def base_scenario(name: str) -> str:
    """``asphalt_85kmh_seed8609`` -> ``asphalt_85kmh``; any other name unchanged."""
    head, sep, tail = name.rpartition(_SEED_SUFFIX)
    return head if sep and tail.isdigit() and head in STOCHASTIC else name


def seed_of(name: str) -> int | None:
    """The road seed of a stochastic scenario or realisation, else None."""
    base = base_scenario(name)
    if base not in STOCHASTIC:
        return None
    return STOCHASTIC[base][0] if base == name else int(name.rpartition(_SEED_SUFFIX)[2])


def case_name(scenario: str, configuration: str) -> str:
    """File stem of one (scenario, configuration) run, e.g. ``bump_20kmh_active_ds4000``."""
    return f"{scenario}_{configuration}"


def cases(scenarios: list[str] | None = None,
          configurations: list[str] | None = None) -> list[tuple[Scenario, Configuration]]:
    """Every (scenario, configuration) pair, optionally filtered, in table order."""
    chosen = [get_scenario(s) for s in scenarios] if scenarios else list(SCENARIOS.values())
    if configurations:
        for c in configurations:
            get_configuration(c)
    out = []
    for s in chosen:
        for c in s.configurations:
            if configurations and c not in configurations:
                continue
            out.append((s, CONFIGURATIONS[c]))
    return out
