"""``cosim check --probe``: does a plant FMU *behave* as its interface says, through its mapping?

A mapping can name the right variables and still be wrong: a flipped sign, two corners swapped,
millimetres declared as metres. The probe finds those before any closed-loop run. It runs short
open-loop experiments on the FMU with cosim's own master (the component exactly as a system
file would have it: mapping, units, Model Exchange solver), and compares the responses with the
expectations the interface publishes as data (``[probe]`` of the interface TOML):

* rest with zero inputs and with the static command: does the plant carry its weight by itself,
  and which controller setting follows (the interface's ``static_property``);
* a step of each input family (force at each corner, road under each wheel, accelerations): the
  sign of each response, which corner responds most (swapped corners), ratios to the input
  (unit factors such as 1000, 57.3, 3.6);
* relations between outputs (a rate is the derivative of its displacement; the cab moves about as
  far as its strokes say): sign flips and unit factors of single outputs;
* static corner stiffness and the lowest modes it saw (a linear-prediction fit of the responses).

Every experiment's response is its difference to the baseline rest run, so a plant that needs a
static force is probed around it. Findings are plain sentences; any finding makes the exit code 1.
The module is generic: nothing here knows about trucks, only the interface data does.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CosimError, SimulationError
from .mapping import Interface, load_mapping

__all__ = ["Plant", "ProbeReport", "probe", "run_probe"]


# ---------------------------------------------------------------------------------------------
# the plan (interface data) and the plant under test
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Expectation:
    signal: str
    measure: str                          # static | integral | first
    sign: int = 0                         # +1, -1 or 0 (no sign expected)
    largest_of: tuple[str, ...] = ()      # the signal must respond most of this group
    ratio: tuple[float, float] | None = None   # measure / input step must lie in this range


@dataclass(frozen=True)
class Experiment:
    name: str
    family: str
    what: str
    set: dict[str, float]
    expect: tuple[Expectation, ...]
    ramp: float
    stiffness: dict[str, Any] | None = None


@dataclass
class Plan:
    step: float
    duration: float
    step_time: float
    settle: float
    first: float
    relative_floor: float
    experiments: list[Experiment]
    relations: list[dict[str, Any]]
    modes: list[dict[str, Any]]
    hold_signals: list[str]
    hold_tolerance: float
    static_command: dict[str, float]
    data: dict[str, Any]


def _expectation(e: dict, groups: dict[str, list[str]], where: str) -> Expectation:
    if not isinstance(e, dict) or "signal" not in e or e.get("measure") not in ("static", "integral", "first"):
        raise CosimError(f"{where}: every expectation needs signal = \"...\" and measure = static|integral|first")
    group = e.get("largest_of")
    if group is not None and group not in groups:
        raise CosimError(f"{where}: largest_of = {group!r} is not in [probe.groups]")
    sign = {"+": 1, "-": -1, None: 0}.get(e.get("sign"))
    if sign is None:
        raise CosimError(f"{where}: sign must be \"+\" or \"-\"")
    ratio = tuple(e["ratio"]) if "ratio" in e else None
    return Expectation(e["signal"], e["measure"], sign, tuple(groups.get(group, ())) if group else (),
                       (float(ratio[0]), float(ratio[1])) if ratio else None)


def load_plan(interface: Interface) -> Plan:
    """The interface's [probe] table as a plan; a malformed one is a one-line error naming the file."""
    d = interface.probe
    where = f"{interface.path or interface.name}: [probe]"
    if not d.get("experiments"):
        raise CosimError(f"interface {interface.name!r} publishes no probe experiments ([[probe.experiments]] in "
                         f"{interface.path}); --probe has nothing to run")
    groups = d.get("groups", {})
    ramp = float(d.get("ramp", d.get("step", 1e-3)))
    experiments = []
    for x in d["experiments"]:
        if not isinstance(x.get("set"), dict) or not x.get("name"):
            raise CosimError(f"{where}: every experiment needs name = \"...\" and set = {{ input = step }}")
        expect = tuple(_expectation(e, groups, f"{where} experiment {x['name']!r}") for e in x.get("expect", []))
        experiments.append(Experiment(x["name"], x.get("family", x["name"]), x.get("what", x["name"]),
                                      {k: float(v) for k, v in x["set"].items()}, expect,
                                      float(x.get("ramp", ramp)), x.get("stiffness")))
    try:
        return Plan(step=float(d.get("step", 1e-3)), duration=float(d.get("duration", 4.0)),
                    step_time=float(d.get("step_time", 0.5)), settle=float(d.get("settle", 1.0)),
                    first=float(d.get("first", 0.3)), relative_floor=float(d.get("relative_floor", 0.02)),
                    experiments=experiments, relations=list(d.get("relations", [])), modes=list(d.get("modes", [])),
                    hold_signals=list(d.get("hold_signals", [])), hold_tolerance=float(d.get("hold_tolerance", 0.0)),
                    static_command={k: float(v) for k, v in d.get("static_command", {}).items()}, data=d)
    except (TypeError, ValueError) as exc:
        raise CosimError(f"{where}: {exc}") from None


@dataclass
class Plant:
    """The component under test, as a system file would give it."""

    fmu: Path
    interface: Interface
    mapping: str | dict | None = None      # a mapping file, an inline table, or None (interface names)
    parameters: dict[str, Any] = field(default_factory=dict)
    solver: str | None = None
    solver_step: float | None = None
    base_dir: Path = field(default_factory=Path.cwd)

    def mapping_ref(self) -> str | dict:
        return self.mapping if self.mapping is not None else {"interface": str(self.interface.path)}

    def label(self) -> str:
        m = self.mapping if isinstance(self.mapping, str) else None
        return f"{self.fmu.name}" + (f" through {Path(m).name}" if m else "")


# ---------------------------------------------------------------------------------------------
# running the experiments with cosim's master
# ---------------------------------------------------------------------------------------------

@dataclass
class Run:
    t: np.ndarray
    cols: dict[str, np.ndarray]


def _resolved_names(plant: Plant) -> tuple[list[str], list[str]]:
    """(interface inputs, interface outputs) the plant offers through its mapping."""
    from .fmu import load_fmu_info
    from .mapping import resolve

    info = load_fmu_info(plant.fmu)
    mapping = load_mapping(plant.mapping_ref(), plant.base_dir)
    res = resolve(mapping, info.variables, info.units, plant.interface)
    if res.problems:
        raise CosimError(f"{plant.label()}: {res.problems[0]} (run `cosim check` without --probe for the full list)")
    iv = plant.interface.variables
    ins = [n for n in res.aliases if iv[n].causality == "input"]
    outs = [n for n in res.aliases if iv[n].causality == "output"]
    return ins, outs


def _write_inputs(path: Path, inputs: list[str], base: dict[str, float], step: dict[str, float], plan: Plan,
                  ramp: float) -> None:
    rows = [(0.0, base), (plan.duration, base)]
    if step:
        after = {k: base.get(k, 0.0) + step.get(k, 0.0) for k in inputs}
        rows = [(0.0, base), (plan.step_time, base), (plan.step_time + ramp, after), (plan.duration, after)]
    lines = [",".join(["time", *inputs])]
    for t, values in rows:
        lines.append(",".join([repr(t)] + [repr(float(values.get(k, 0.0))) for k in inputs]))
    path.write_text("\n".join(lines) + "\n")


def run_experiment(plant: Plant, plan: Plan, name: str, inputs: list[str], outputs: list[str],
                   base: dict[str, float], step: dict[str, float], ramp: float, out: Path) -> Run:
    """One open-loop run of the plant alone, inputs from a CSV table, outputs in interface names."""
    from .api import System
    from .system import ComponentSpec, Experiment as Exp, InputTable, Outputs, SystemSpec

    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    csv = folder / "inputs.csv"
    _write_inputs(csv, inputs, base, step, plan, ramp)
    comp = ComponentSpec(name="plant", fmu=str(plant.fmu), mapping=plant.mapping_ref(), parameters=dict(plant.parameters),
                         solver=plant.solver, solver_step=plant.solver_step, base_dir=plant.base_dir,
                         guards=False)   # the probe looks at implausible values itself, as findings
    table = InputTable(file=csv, mapping={k: f"plant.{k}" for k in inputs}, interpolation="linear",
                       label=f"probe {name} inputs")
    spec = SystemSpec(experiment=Exp(start=0.0, stop=plan.duration, step=plan.step), components={"plant": comp},
                      inputs=[table], outputs=Outputs(variables=[f"plant.{k}" for k in outputs]))
    result = System(spec).run(out=folder)
    df = result.df
    if not result.complete:
        raise CosimError(f"probe experiment {name!r} did not complete: {result.meta.get('error', '?')}")
    return Run(np.asarray(df.index, dtype=float), {k: df[f"plant.{k}"].to_numpy(dtype=float) for k in outputs})


# ---------------------------------------------------------------------------------------------
# measures
# ---------------------------------------------------------------------------------------------

def measure(run: Run, base: Run, signal: str, kind: str, plan: Plan) -> float | None:
    """The response of ``signal`` (experiment minus baseline) by ``kind``; None if the plant lacks it."""
    if signal not in run.cols or signal not in base.cols:
        return None
    t = run.t
    resp = run.cols[signal] - base.cols[signal]
    after = t >= plan.step_time - 1e-12
    if kind == "static":
        return float(np.mean(resp[t >= t[-1] - plan.settle - 1e-12]))
    if kind == "integral":
        return float(np.trapezoid(resp[after], t[after]))
    seg = resp[after & (t <= plan.step_time + plan.first + 1e-12)]
    return first_lobe(seg)


def first_lobe(seg: np.ndarray) -> float:
    """The extreme of the first excursion that reaches half the window's peak (the immediate reaction)."""
    if seg.size == 0 or not np.any(seg):
        return 0.0
    peak = float(np.max(np.abs(seg)))
    i0 = int(np.argmax(np.abs(seg) >= 0.5 * peak))
    start = i0
    while start > 0 and np.sign(seg[start - 1]) == np.sign(seg[i0]):
        start -= 1
    end = i0
    while end + 1 < seg.size and np.sign(seg[end + 1]) == np.sign(seg[i0]):
        end += 1
    lobe = seg[start:end + 1]
    return float(lobe[np.argmax(np.abs(lobe))])


def _factor(ratio: float, factors: list[list]) -> str:
    """' (off by x1000: mm or kN declared as m or N, ...)' when a ratio is a unit-like factor."""
    r = abs(ratio)
    if r == 0 or not math.isfinite(r):
        return ""
    for f, why in factors:
        for value, text in ((float(f), f"x{float(f):g}"), (1.0 / float(f), f"x1/{float(f):g}")):
            if abs(math.log(r / value)) < math.log(1.3):
                return f" (off by {text}: {why})"
    return ""


def _factor_into(value: float, lo: float, hi: float, factors: list[list]) -> str:
    """' (xF would put it in range: why)' for the unit-like factor that brings ``value`` into [lo, hi]."""
    for f, why in factors:
        for k, text in ((float(f), f"x{float(f):g}"), (1.0 / float(f), f"x1/{float(f):g}")):
            if lo <= abs(value) * k <= hi:
                return f" ({text} would put it in range: {why})"
    return ""


# ---------------------------------------------------------------------------------------------
# the analysis
# ---------------------------------------------------------------------------------------------

@dataclass
class ProbeReport:
    plant: str
    facts: list[str] = field(default_factory=list)        # what it measured (always printed)
    findings: list[str] = field(default_factory=list)     # what is wrong (exit 1)
    fixes: list[str] = field(default_factory=list)        # the likely causes, in plain words
    properties: dict[str, Any] = field(default_factory=dict)   # what the mapping should state
    stiffness: dict[str, float] = field(default_factory=dict)            # "input -> output" -> N/m
    modes: dict[str, tuple[float, float]] = field(default_factory=dict)   # name -> (Hz, damping ratio)
    wrong_sign: dict[str, list[str]] = field(default_factory=dict)        # signal -> experiments
    checked_sign: dict[str, int] = field(default_factory=dict)            # signal -> sign expectations
    swaps: dict[str, dict[str, str]] = field(default_factory=dict)        # family -> {expected: got}
    signs: dict[str, str] = field(default_factory=dict)                   # signal -> the interface's sign text
    inconsistent: dict[str, float] = field(default_factory=dict)          # signal -> size against its group
    failed: list[str] = field(default_factory=list)                       # experiments whose run failed
    stiffness_off: list[tuple[str, str, float]] = field(default_factory=list)   # (input, output, N/m) implausible

    @property
    def ok(self) -> bool:
        return not self.findings

    def text(self) -> str:
        lines = [f"probe of {self.plant}:"]
        lines += [f"  {f}" for f in self.facts]
        lines += [f"  FINDING  {f}" for f in self.findings]
        if self.fixes:
            lines.append("what to fix:")
            lines += [f"  - {f}" for f in self.fixes]
        lines.append(f"{len(self.findings)} finding(s)" + ("" if self.findings else
                                                          ": the plant behaves as the interface says"))
        return "\n".join(lines)


def _si(x: float, unit: str) -> str:
    """3 significant digits with a k/M prefix (73.8 kN/m)."""
    for factor, prefix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= factor:
            return f"{x / factor:.3g} {prefix}{unit}"
    return f"{x:.3g} {unit}"


def _mm(x: float) -> str:
    return f"{x * 1e3:+.1f} mm"


def _static_weight(plan: Plan, zero: Run, command: Run | None, report: ProbeReport) -> Run:
    """Which rest run holds the nominal height; the facts and the property that follows. Returns the baseline."""
    d = plan.data
    sig = [s for s in plan.hold_signals if s in zero.cols]
    if not sig:
        return zero
    s0 = {s: float(np.mean(zero.cols[s][zero.t >= zero.t[-1] - plan.settle])) for s in sig}
    worst0 = max(abs(v) for v in s0.values())
    zero_text = ", ".join(f"{s} {_mm(v)}" for s, v in s0.items())
    prop = d.get("static_property")
    if worst0 <= plan.hold_tolerance:
        report.facts.append(f"static weight: at zero input the plant holds its nominal height ({zero_text}): "
                            f"{d.get('at_zero', 'it carries its own weight')}")
        if prop:
            report.properties[prop] = False
        return zero
    if command is None:
        report.facts.append(f"static weight: at zero input the plant moves off its nominal height ({zero_text})")
        return zero
    sc = {s: float(np.mean(command.cols[s][command.t >= command.t[-1] - plan.settle])) for s in sig}
    worst_c = max(abs(v) for v in sc.values())
    cmd_text = ", ".join(f"{s} {_mm(v)}" for s, v in sc.items())
    ratio = float(np.mean([(sc[s] - s0[s]) / -s0[s] for s in sig if abs(s0[s]) > plan.hold_tolerance]))
    if worst_c <= max(plan.hold_tolerance, 0.25 * worst0) and 0.5 < ratio < 2.0:
        report.facts.append(f"static weight: at zero input the cab settles at {zero_text}; with "
                            f"{d.get('static_command_what', 'the static command')} it holds its nominal height "
                            f"({cmd_text}): {d.get('at_command', 'the inputs must carry its weight')}")
        if worst_c > plan.hold_tolerance:
            report.facts.append(f"static weight: the static command leaves {cmd_text} (the plant's weight or geometry "
                                "differs from the command's; a controller with integral action takes it up)")
        if prop:
            report.properties[prop] = True
        return command
    why = _factor(ratio, d.get("factors", []))
    if ratio < 0:
        why = " (the static command moves the cab the other way: the sign of the force inputs is flipped?)"
    report.findings.append(
        f"the plant holds its nominal height neither at zero input ({zero_text}) nor with "
        f"{d.get('static_command_what', 'the static command')} ({cmd_text}); the command moved the strokes "
        f"{ratio:.3g} times as far as needed{why}")
    return zero


def _check_expectation(report: ProbeReport, plan: Plan, x: Experiment, e: Expectation, runs: dict[str, Run],
                       base: Run, peaks: dict[tuple[str, str, str], float]) -> None:
    v = measure(runs[x.name], base, e.signal, e.measure, plan)
    if v is None:
        return
    peak = peaks.get((e.signal, e.measure, x.family), 0.0)
    if peak < 1e-15 or abs(v) < plan.relative_floor * peak:
        report.findings.append(f"{e.signal} does not respond to {x.what} ({e.measure} response {v:.3g}, "
                               f"{abs(v) / peak if peak else 0:.1%} of its largest to this kind of input): is it "
                               "mapped to the right variable?")
        return
    if e.sign:
        report.checked_sign[e.signal] = report.checked_sign.get(e.signal, 0) + 1
        if np.sign(v) != e.sign:
            report.wrong_sign.setdefault(e.signal, []).append(x.name)
            report.findings.append(f"{e.signal} moves the wrong way after {x.what}: {e.measure} response {v:+.3g}, "
                                   f"the interface expects {'+' if e.sign > 0 else '-'} "
                                   f"({report.signs.get(e.signal, 'see the interface')})")
    if e.ratio:
        amplitude = next(iter(x.set.values()))
        r = v / amplitude
        if not e.ratio[0] <= r <= e.ratio[1]:
            report.findings.append(f"{e.signal} responds to {x.what} with {r:.4g} times the input (expected "
                                   f"{e.ratio[0]:g} to {e.ratio[1]:g}){_factor(r, plan.data.get('factors', []))}")
    if e.largest_of:
        _check_largest(report, plan, x, e, runs, base)


def _check_largest(report: ProbeReport, plan: Plan, x: Experiment, e: Expectation, runs: dict[str, Run],
                   base: Run) -> None:
    values: dict[str, float] = {}
    for s in e.largest_of:
        v = measure(runs[x.name], base, s, e.measure, plan)
        if v is not None:
            values[s] = v
    if e.signal not in values:
        return
    values = {s: v for s, v in values.items() if s not in report.inconsistent or s == e.signal}
    winner = max(values, key=lambda s: abs(values[s]))
    if e.signal in report.inconsistent:
        return
    if winner != e.signal and abs(values[winner]) > 1.2 * abs(values[e.signal]):
        report.swaps.setdefault(x.family, {})[e.signal] = winner
        report.findings.append(f"{x.what} moves {winner} most ({_mm(values[winner])}), not {e.signal} "
                               f"({_mm(values[e.signal])}): corners swapped in the mapping?")


def _stiffness(report: ProbeReport, plan: Plan, x: Experiment, runs: dict[str, Run], base: Run) -> None:
    st = x.stiffness
    if not st:
        return
    ds = measure(runs[x.name], base, st["output"], "static", plan)
    df = x.set.get(st["input"])
    if ds is None or df is None or ds == 0:
        return
    k = df / ds
    report.stiffness[f"{st['input']} -> {st['output']}"] = k
    lo, hi = st.get("range", (0.0, math.inf))
    if not lo <= k <= hi:
        report.stiffness_off.append((st["input"], st["output"], k))
        why = _factor_into(k, lo, hi, plan.data.get("factors", [])) if k > 0 else \
            " (negative: a force up compresses the corner; the sign of the force or the stroke is flipped)"
        report.findings.append(f"static stiffness {st['input']} -> {st['output']} is {_si(k, st.get('unit', ''))}, "
                               f"outside the plausible {lo:g} to {hi:g} ({st.get('reason', '')}){why}")


def _weighted(runs: dict[str, Run], base: Run, spec: dict, experiment: str, plan: Plan) -> float | None:
    total = 0.0
    for sig, w in spec["signal"].items():
        v = measure(runs[experiment], base, sig, spec["measure"], plan)
        if v is None:
            return None
        total += float(w) * v
    return total


def _relation_ratio(report: ProbeReport, plan: Plan, rel: dict, runs: dict[str, Run], base: Run) -> None:
    pairs = []
    for name in rel.get("experiments", []):
        if name not in runs:
            return
        va, vb = _weighted(runs, base, rel["a"], name, plan), _weighted(runs, base, rel["b"], name, plan)
        if va is None or vb is None:
            return
        pairs.append((va, vb))
    a, b = np.array(pairs).T if pairs else (np.zeros(0), np.zeros(0))
    if not pairs or float(a @ a) <= 1e-30:
        return
    lo, hi = rel["range"]
    why = f" ({rel['reason']})" if rel.get("reason") else ""
    if float(b @ b) < 1e-6 * float(a @ a) or abs(float(a @ b)) < 0.9 * math.sqrt(float(a @ a) * float(b @ b)):
        report.findings.append(f"{rel['what']}: they do not move together in {', '.join(rel['experiments'])}{why}; "
                               "one of them is mapped to the wrong variables")
        return
    r = float(a @ b) / float(b @ b)
    if not lo <= r <= hi:
        report.findings.append(f"{rel['what']}: ratio {r:.4g}, expected {lo:g} to {hi:g}{why}"
                               + _factor(r, plan.data.get("factors", [])))


def _relation_derivative(report: ProbeReport, plan: Plan, rel: dict, runs: dict[str, Run], base: Run) -> None:
    sig, of = rel["signal"], rel["of"]
    ys, ds = [], []
    for run in runs.values():
        if sig not in run.cols or of not in run.cols:
            return
        ys.append(run.cols[sig] - base.cols[sig])
        ds.append(np.gradient(run.cols[of] - base.cols[of], run.t))
    y, d = np.concatenate(ys), np.concatenate(ds)
    if float(d @ d) <= 1e-30 or float(y @ y) <= 1e-30:
        return
    k = float(d @ y) / float(d @ d)
    c = float(d @ y) / math.sqrt(float(d @ d) * float(y @ y))
    if abs(c) < 0.9:
        report.findings.append(f"{sig} does not behave like the rate of {of} (correlation {c:.2f} with d/dt {of}): "
                               f"one of them is mapped to the wrong variable (another corner, or an acceleration?)")
    elif not 0.8 <= k <= 1.25:
        what = "one of them has the wrong sign" if k < 0 else "their units disagree"
        report.findings.append(f"{sig} = {k:.4g} x d/dt {of}: {what}" + _factor(k, plan.data.get("factors", [])))


def _modes(report: ProbeReport, plan: Plan, runs: dict[str, Run], base: Run) -> None:
    for m in plan.modes:
        if any(e not in runs for e in m["combine"]) or m["signal"] not in base.cols:
            continue
        t = base.t
        y = sum(float(w) * (runs[e].cols[m["signal"]] - base.cols[m["signal"]]) for e, w in m["combine"].items())
        found = dominant_mode(t, np.asarray(y), plan.step_time)
        if found is None:
            report.facts.append(f"mode {m['name']}: no oscillation seen in {m['signal']} (over-damped or none)")
            continue
        report.modes[m["name"]] = found
        lo, hi = m.get("range", (0.0, math.inf))
        if not lo <= found[0] <= hi:
            report.findings.append(f"the {m['name']} mode is at {found[0]:.3g} Hz, outside the plausible {lo:g} to "
                                   f"{hi:g} Hz (time in another unit?)")


def dominant_mode(t: np.ndarray, y: np.ndarray, t0: float, rate: float = 200.0,
                  order: int = 12) -> tuple[float, float] | None:
    """(natural frequency Hz, damping ratio) of the largest oscillatory component of y after t0.

    Linear prediction (Prony): fit y[n] = sum a_k y[n-k] on the free response sampled at ``rate``,
    the roots of the predictor are the modes; their amplitudes come from a least-squares fit.
    """
    sel = t >= t0
    tt, yy = t[sel], y[sel]
    if tt.size < 50:
        return None
    every = max(1, int(round(1.0 / (rate * (tt[1] - tt[0])))))
    yy = yy[::every]
    yy = yy - yy[-max(5, yy.size // 4):].mean()   # about the final value: the free response
    fs = 1.0 / (every * (tt[1] - tt[0]))
    n = yy.size
    if n <= 3 * order or not np.any(yy):
        return None
    a_mat = np.column_stack([yy[order - k - 1:n - k - 1] for k in range(order)])
    coef = np.linalg.lstsq(a_mat, yy[order:], rcond=None)[0]
    if np.linalg.norm(a_mat @ coef - yy[order:]) > 0.05 * np.linalg.norm(yy[order:]):
        return None   # not a sum of decaying modes (a run-away or nonlinear response)
    z = np.roots(np.r_[1.0, -coef])
    z = z[(np.abs(z) > 1e-9) & (np.abs(z) < 1.0 + 1e-9)]
    if z.size == 0:
        return None
    vander = np.vander(z, n, increasing=True).T
    amp = np.abs(np.linalg.lstsq(vander, yy.astype(complex), rcond=None)[0])
    best = None
    for zk, ak in zip(z, amp, strict=True):
        s = np.log(zk) * fs
        if s.imag <= 1e-6:
            continue
        wn = abs(s)
        zeta = -s.real / wn
        if 0 < zeta < 0.9 and s.imag / (2 * math.pi) < fs / 4 and (best is None or ak > best[0]):
            best = (ak, wn / (2 * math.pi), zeta)
    return (float(best[1]), float(best[2])) if best else None


def _diagnose(report: ProbeReport, plan: Plan) -> None:
    """The likely causes behind the findings, in plain words."""
    flipped = [s for s, exps in report.wrong_sign.items()
               if len(exps) >= 2 and len(exps) >= 0.75 * report.checked_sign.get(s, 0)]
    for s in flipped:
        report.fixes.append(f"the sign of {s} is flipped (it moved the wrong way in {len(report.wrong_sign[s])} of "
                            f"{report.checked_sign[s]} experiments): add scale = -1.0 to its mapping entry (or remove "
                            "it)")
    for x in plan.experiments:
        signed = [e.signal for e in x.expect if e.sign and e.signal not in flipped]
        wrong = [s for s in signed if x.name in report.wrong_sign.get(s, [])]
        if len(signed) >= 2 and len(wrong) == len(signed):
            report.fixes.append(f"the sign of {', '.join(x.set)} is flipped: {x.what} moved every response the "
                                "wrong way")
    _diagnose_swaps(report, plan)
    for sig, r in report.inconsistent.items():
        report.fixes.append(f"the unit or scale of {sig} is wrong: it is {r:.4g} times the size of its siblings"
                            + _factor(r, plan.data.get("factors", [])))
    if report.stiffness_off:
        ins = ", ".join(sorted({i for i, _, _ in report.stiffness_off}))
        outs = ", ".join(sorted({o for _, o, _ in report.stiffness_off}))
        report.fixes.append(f"the static stiffness is implausible ({report.stiffness_off[0][2]:.4g} N/m): check the "
                            f"units of {ins} and of {outs} (a unit declared wrongly shows up as a factor like 1000)")
    if report.failed:
        report.fixes.append(f"{len(report.failed)} experiment(s) failed ({', '.join(report.failed)}): an input's unit "
                            "or sign is far off (the plant ran away); see the findings")


def _diagnose_swaps(report: ProbeReport, plan: Plan) -> None:
    by_family = report.swaps
    stim = {(x.family, e.signal): next(iter(x.set)) for x in plan.experiments for e in x.expect if e.largest_of}
    families = {x.family for x in plan.experiments if any(e.largest_of for e in x.expect)}
    common = None
    if len(families) >= 2:
        maps = [by_family.get(f, {}) for f in families]
        common = {k: v for k, v in maps[0].items() if all(m.get(k) == v for m in maps[1:])}
    if common:
        pairs = sorted({tuple(sorted((k, v))) for k, v in common.items()})
        report.fixes.append("outputs swapped: " + "; ".join(f"{a} and {b}" for a, b in pairs)
                            + " (every kind of input moves the other one): swap them in the mapping")
    for family, swaps in by_family.items():
        rest = {k: v for k, v in swaps.items() if not common or common.get(k) != v}
        if not rest:
            continue
        pairs = sorted({tuple(sorted((stim.get((family, k), k), stim.get((family, v), v)))) for k, v in rest.items()})
        alone = len(families) < 2
        report.fixes.append(f"{family} inputs swapped: " + "; ".join(f"{a} and {b}" for a, b in pairs)
                            + (" (or the outputs they move: only one kind of input tested)" if alone else
                               " act on each other's corner: swap them in the mapping"))


def probe(plant: Plant, *, out: Path | str | None = None) -> ProbeReport:
    """Run every experiment of the plant's interface on it and compare; see the module docstring."""
    plan = load_plan(plant.interface)
    inputs, outputs = _resolved_names(plant)
    report = ProbeReport(plant=plant.label(),
                         signs={n: v.sign for n, v in plant.interface.variables.items() if v.sign})
    with tempfile.TemporaryDirectory(prefix="cosim-probe-") as tmp:
        folder = Path(out) if out is not None else Path(tmp)

        def run(name: str, what: str, base: dict[str, float], step: dict[str, float], ramp: float) -> Run | None:
            try:
                return run_experiment(plant, plan, name, inputs, outputs, base, step, ramp, folder)
            except SimulationError as exc:
                report.findings.append(f"{what}: the run failed ({str(exc).split('; results so far')[0]})")
                report.failed.append(name)
                return None

        zero = run("rest_zero", "the rest run at zero input", {}, {}, plan.step)
        if zero is None:
            return report
        command = run("rest_command", f"the rest run with {plan.data.get('static_command_what', 'the static command')}",
                      plan.static_command, {}, plan.step) if plan.static_command else None
        base = _static_weight(plan, zero, command, report)
        base_inputs = plan.static_command if base is command else {}
        runs = {}
        for x in plan.experiments:
            if all(k in inputs for k in x.set) and (r := run(x.name, x.what, base_inputs, x.set, x.ramp)) is not None:
                runs[x.name] = r
    _ranges(report, plant.interface, {"rest_zero": zero, **({"rest_command": command} if command else {}), **runs})
    _analyse(report, plan, runs, base)
    n_runs = len(runs) + len(report.failed) + (2 if plan.static_command else 1)
    report.facts.insert(0, f"{n_runs} open-loop experiments of {plan.duration:g} s at {plan.step * 1e3:g} ms, run by "
                           "cosim's master (responses relative to the rest run)")
    return report


def _ranges(report: ProbeReport, interface: Interface, runs: dict[str, Run]) -> None:
    """Outputs outside their plausible range in any run (the probe runs without guards, to see them)."""
    out = []
    for name, iv in interface.variables.items():
        if iv.range is None:
            continue
        worst = None
        for exp, run in runs.items():
            if name in run.cols and run.cols[name].size:
                v = run.cols[name][np.argmax(np.abs(run.cols[name]))]
                if not iv.range[0] <= v <= iv.range[1] and (worst is None or abs(v) > abs(worst[0])):
                    worst = (float(v), exp)
        if worst is not None:
            out.append(f"{name} {worst[0]:.4g} {iv.unit or ''} in {worst[1]} (plausible {iv.range[0]:g} to "
                       f"{iv.range[1]:g})")
    if out:
        report.findings.append(f"{len(out)} output(s) outside their plausible ranges (interface {interface.name}): "
                               + "; ".join(out) + ". A unit declared wrongly, or an input so far off that the plant "
                               "runs away")


def _groups(report: ProbeReport, plan: Plan, runs: dict[str, Run], base: Run) -> None:
    """Members of a group (e.g. the four strokes) must respond with similar magnitudes."""
    factors = plan.data.get("factors", [])
    for group, members in plan.data.get("groups", {}).items():
        size = {m: max((float(np.max(np.abs(r.cols[m] - base.cols[m]))) for r in runs.values() if m in r.cols),
                       default=0.0) for m in members if m in base.cols}
        typical = float(np.median(list(size.values()))) if size else 0.0
        if typical <= 0:
            continue
        for m, v in size.items():
            r = v / typical
            if r > 20 or r < 0.05:
                report.inconsistent[m] = r
                report.findings.append(f"{m} moves {r:.4g} times as much as the typical one of its group {group} "
                                       f"({', '.join(members)}){_factor(r, factors)}: its unit or scale is wrong")


def _analyse(report: ProbeReport, plan: Plan, runs: dict[str, Run], base: Run) -> None:
    _groups(report, plan, runs, base)
    peaks: dict[tuple[str, str, str], float] = {}   # the largest response per signal, measure and input family
    for x in plan.experiments:
        for e in x.expect if x.name in runs else ():
            v = measure(runs[x.name], base, e.signal, e.measure, plan)
            if v is not None:
                key = (e.signal, e.measure, x.family)
                peaks[key] = max(peaks.get(key, 0.0), abs(v))
    for x in plan.experiments:
        if x.name not in runs:
            continue
        for e in x.expect:
            _check_expectation(report, plan, x, e, runs, base, peaks)
        _stiffness(report, plan, x, runs, base)
    for rel in plan.relations:
        involved = {rel.get("signal"), rel.get("of")} | set(rel.get("a", {}).get("signal", {})) \
            | set(rel.get("b", {}).get("signal", {}))
        if rel.get("kind") == "derivative":
            _relation_derivative(report, plan, rel, runs, base)
        elif rel.get("kind") == "ratio" and not involved & set(report.inconsistent):
            _relation_ratio(report, plan, rel, runs, base)
    _modes(report, plan, runs, base)
    if report.stiffness:
        report.facts.append("static stiffness: " + ", ".join(f"{k} {_si(v, 'N/m')}" for k, v in report.stiffness.items()))
    if report.modes:
        ordered = sorted(report.modes.items(), key=lambda kv: kv[1][0])
        report.facts.append("lowest modes seen: " + ", ".join(f"{n} {f:.2f} Hz (damping ratio {z:.2f})"
                                                              for n, (f, z) in ordered))
    _diagnose(report, plan)


# ---------------------------------------------------------------------------------------------
# the command line (cosim check --probe)
# ---------------------------------------------------------------------------------------------

def _parameters(items: list[str]) -> dict[str, Any]:
    import tomllib

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise CosimError(f"--set {item!r}: write it as NAME=VALUE (a parameter of the FMU)")
        name, text = item.split("=", 1)
        try:
            out[name.strip()] = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[name.strip()] = text.strip()
    return out


def run_probe(info, args: argparse.Namespace, interface: Interface) -> int:
    """``cosim check FMU --probe``: print the report; 1 on any finding."""
    mapping = str(Path(args.mapping).resolve()) if args.mapping else None
    plant = Plant(fmu=Path(info.path), interface=interface, mapping=mapping,
                  parameters=_parameters(getattr(args, "set", [])), solver=getattr(args, "solver", None),
                  solver_step=getattr(args, "solver_step", None))
    report = probe(plant, out=getattr(args, "probe_out", None))
    print(report.text())
    if report.properties and report.ok:
        print("state it in the mapping: [properties] " + ", ".join(
            f"{k} = {'true' if v is True else 'false' if v is False else v}" for k, v in report.properties.items()))
    return 0 if report.ok else 1
