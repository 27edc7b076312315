"""Controller redesign against Table I on third-party plants with other cabins (full-length runs).

    python benchmarks/design_thirdparty.py [--out DIR] [--variant geometry] [--rule active] [--extras]
    python benchmarks/design_thirdparty.py --variant geometry --refpoint-scan [--refpoints -0.5,...,0.5]
    python benchmarks/design_thirdparty.py --variant geometry --refpoint-2d [--refpoints ...] [--actuation ...]

Builds the pythonfmu plant (examples/thirdparty), and for each variant (its FMU parameters):
identifies the cabin (controller/identify.py), redesigns the controller (controller/design.py, every
rule of ``design.RULES`` or those given with ``--rule``) and runs the redesigns and the Table I
controller through the 20 km/h bump, the class-A asphalt and the small I/O step test
(controller/objectives.py). Prints one table per variant: RCI, I/O leakage, levelling times, peak
force and peak / mean actuator power. ``--extras`` adds the studies of controller/README.md: each rule
with ``compensate_damping``, rule poles with 1.3 x skyhook, rule active with 1.2 x heave skyhook and
with Table I's l_f, l_r left in the controller. About 30 s per variant, 1.5 min with ``--extras``.
``--refpoint-scan`` instead runs rule poles with the controller's modal origin moved ``x_ref`` ahead of
the identified CG (``design.redesign(..., x_ref=X)``, one run per offset, Table I first) and prints RCI,
leakage and the linear driver / chassis-pitch transmission per offset. ``--refpoint-2d`` moves the
actuation origin x_ref (``--actuation``) and the sensing origin x_sense (``--refpoints``) separately
(``redesign(..., x_ref=A, x_sense=S)``, the controller FMU's ``x_sense``). Every variant also runs rule
poles with ``--reference mounts`` (``design.reference_points``: heave sensed at the centre of the mounts).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controller.design import (RULES, CabinParameters, active_stiffness, reference_points, allocation_matrix, corner_matrix,  # noqa: E402
                               fmu_parameters, integral_gains, modal_mass, modal_matrix, redesign, skyhook_gains,
                               spring_compensation_matrix, spring_coupling_matrix, stroke_to_modal_matrix)
from controller.identify import identify_cabin  # noqa: E402
from controller.objectives import Plant, constraints, evaluate_design  # noqa: E402
from cosim.mapping import load_mapping  # noqa: E402

TP = ROOT / "examples" / "thirdparty"
MAPPING = TP / "pythonfmu_plant_mapping.toml"
#: pythonfmu parameter names and units (k_corner kN/m, c_corner kN s/m)
VARIANTS = {
    "geometry (S forward, wider, lower CG)": dict(l_front=0.70, l_rear=1.40, b_left=0.65, b_right=0.65, h_cg=0.80),
    "heavier, softer (1650 kg, 45 kN/m)": dict(l_front=0.75, l_rear=1.35, b_left=0.62, b_right=0.62, h_cg=0.85,
                                               m_cab=1650.0, Jx_cab=1350.0, Jy_cab=1900.0, k_corner=45.0,
                                               c_corner=3.0),
    "lighter (1000 kg)": dict(l_front=0.80, l_rear=1.00, b_left=0.60, b_right=0.60, h_cg=0.90, m_cab=1000.0,
                              Jx_cab=800.0, Jy_cab=750.0, k_corner=50.0, c_corner=3.5),
}
ROWS = ("bump_rci", "asphalt_rci", "io_leak_heave_pitch", "io_leak_pitch_heave", "io_level_time_heave",
        "io_level_time_roll", "bump_force_peak", "bump_power_peak", "bump_power_mean", "asphalt_power_mean")


def _build(dest: Path) -> Path:
    spec = importlib.util.spec_from_file_location("tp_build", TP / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.build_pythonfmu(dest)


def driver_pitch_transmission(ctl: CabinParameters, cab: CabinParameters, x_drv: float = 0.3,   # pythonfmu x_drv
                              band: tuple[float, float] = (1.5, 6.0)) -> float:
    """Mean |driver vertical acceleration / chassis pitch| in ``band`` Hz [(m/s2)/rad], linear model.

    Cabin ``cab`` (chassis motion imposed, strokes R (q - q_v)) under the modal controller designed for
    ``ctl``: force map A = T(cab) T~(ctl)^-1, stroke map S = pinv(R(ctl)) R(cab); the skyhook uses the
    cabin's own rates. (M s^2 + D s + K_rel) q = K_rel q_v with K_rel = c_s G_s + d_s G_s s - A (c_s G~_s
    - K_act) S + A I S / s; the driver (x_drv ahead of the CG) feels z'' - x_drv theta''. The m g h terms
    are left out.
    """
    A = modal_matrix(cab) @ allocation_matrix(ctl)[:, :3]
    S = stroke_to_modal_matrix(ctl) @ corner_matrix(cab)
    k_ctl = A @ (ctl.c_s * spring_compensation_matrix(ctl) - np.diag(active_stiffness(ctl))) @ S
    k_int, d_sky = A @ np.diag(integral_gains(ctl)) @ S, A @ np.diag(skyhook_gains(ctl))
    G, M = spring_coupling_matrix(cab), np.diag(modal_mass(cab))
    out = []
    for f in np.linspace(*band, 200):
        s = 2j * np.pi * f
        k_rel = cab.c_s * G + cab.d_s * G * s - k_ctl + k_int / s
        acc = s ** 2 * np.linalg.solve(M * s ** 2 + d_sky * s + k_rel, k_rel[:, 2])
        out.append(abs(acc[0] - x_drv * acc[2]))
    return float(np.mean(out))


def _candidates(ident, rules: list[str], extras: bool) -> tuple[dict[str, dict | None], list[str]]:
    """Table I (None: the controller FMU's defaults) and the redesign by each rule, named after it."""
    cands: dict[str, dict | None] = {"table1": None}
    notes: list[str] = []
    for rule in rules:
        design, n = redesign(ident.params, rule=rule)
        notes += [f"{rule}: {x}" for x in n]
        cands[rule] = fmu_parameters(design, ident.carry_static_weight)
        if rule == "poles":
            mounts, _ = redesign(ident.params, rule=rule, x_ref=0.0, x_sense=reference_points(ident.params, "mounts")[1])
            cands[MOUNTS] = fmu_parameters(mounts, ident.carry_static_weight)
        if extras:
            cands[f"{rule} + damper comp."] = {**cands[rule], "compensate_damping": True}
        if extras and rule == "poles":
            sky = design.replace(d_z=1.3 * design.d_z, d_phi=1.3 * design.d_phi, d_theta=1.3 * design.d_theta)
            cands["poles, skyhook x1.3"] = fmu_parameters(sky, ident.carry_static_weight)
        if extras and rule == "active":
            # sensitivity: heave skyhook alone; attribution: Table I's l_f, l_r in the controller (its
            # heave-pitch decoupling error) with the rule's gains
            cands["active, heave skyhook x1.2"] = fmu_parameters(design.replace(d_z=1.2 * design.d_z),
                                                                 ident.carry_static_weight)
            nominal = CabinParameters()
            cands["active, Table I l_f l_r"] = fmu_parameters(design.replace(l_f=nominal.l_f, l_r=nominal.l_r),
                                                              ident.carry_static_weight)
    return cands, notes


#: the candidate of rule poles with --reference mounts
MOUNTS = "poles, mounts"


def _table(res: dict[str, dict], rules: list[str]) -> list[str]:
    names = list(res)
    lines = [f"| {'':22s} | " + " | ".join(names) + " | " + " | ".join(f"{r} vs Table I" for r in rules) + " |",
             "|---|" + "---:|" * (len(names) + len(rules))]
    for k in ROWS:
        a = res["table1"][k]
        lines.append(f"| {k:22s} | " + " | ".join(f"{res[n][k]:.4g}" for n in names) + " | "
                     + " | ".join(f"{(res[r][k] / a - 1) * 100:+.1f} %" for r in rules) + " |")
    return lines


#: the offsets of --refpoint-scan [m, + ahead of the CG]
REFPOINTS = tuple(round(x, 2) for x in np.linspace(-0.5, 0.5, 11))
SCAN_ROWS = ("bump_rci", "asphalt_rci", "io_leak_heave_pitch", "io_leak_pitch_heave", "io_level_time_roll",
             "bump_power_peak")


def _refpoint_scan(ident, plant: Plant, out: Path, offsets: list[float],
                   actuation: list[float] | None = None) -> list[str]:
    """Rule poles about the modal origin x_ref (each offset; with ``actuation``, each x_ref and each sensing
    origin x_sense of ``offsets``), against Table I: one table row per design."""
    cab = ident.params
    cands: dict[str, tuple[CabinParameters, dict | None]] = {"Table I": (CabinParameters(), None)}
    for xa in actuation or [None]:
        for x in offsets:
            design, _ = redesign(cab, rule="poles", x_ref=x if xa is None else xa, x_sense=None if xa is None else x)
            name = f"{x:+.2f}" if xa is None else f"{xa:+.2f} / {x:+.2f}"
            cands[name] = (design, fmu_parameters(design, ident.carry_static_weight))
    lines = ["| x_ref / x_sense [m] | controller l_f / l_r | " + " | ".join(SCAN_ROWS) + " | driver / chassis pitch |",
             "|---:|---|" + "---:|" * (len(SCAN_ROWS) + 1)]
    print("\n".join(lines))
    ref: dict[str, float] = {}
    for name, (design, ctl) in cands.items():
        res = evaluate_design(plant, ctl, out / f"refpoint_{name.replace(' / ', '_')}")
        ref = ref or res
        cells = [f"{res[k]:.4g}" + ("" if name == "Table I" or not k.startswith(("bump_rci", "asphalt", "io_leak"))
                                    else f" ({(res[k] / ref[k] - 1) * 100:+.1f} %)") for k in SCAN_ROWS]
        lines.append(f"| {name} | {design.l_f:.3f} / {design.l_r:.3f} | " + " | ".join(cells)
                     + f" | {driver_pitch_transmission(design, cab):.1f} |")
        print(lines[-1])
        sys.stdout.flush()
    return lines


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/design_thirdparty")
    ap.add_argument("--variant", action="append", help="only these variants (first word of the label)")
    ap.add_argument("--rule", action="append", choices=RULES,
                    help=f"redesign rules to run (repeatable; default all: {', '.join(RULES)})")
    ap.add_argument("--extras", action="store_true",
                    help="also the studies: compensate_damping, 1.3 x skyhook (poles), 1.2 x heave skyhook and "
                         "Table I's l_f, l_r (active)")
    ap.add_argument("--refpoint-scan", action="store_true",
                    help="instead: rule poles with the modal origin moved x_ref ahead of the identified CG, per offset")
    ap.add_argument("--refpoint-2d", action="store_true",
                    help="instead: rule poles with the actuation origin (--actuation) and the sensing origin "
                         "(--refpoints) moved separately")
    ap.add_argument("--refpoints", type=_floats, default=list(REFPOINTS),
                    metavar="X,X,...", help="offsets of --refpoint-scan, sensing offsets of --refpoint-2d [m] "
                                            "(default -0.5 .. 0.5 by 0.1)")
    ap.add_argument("--actuation", type=_floats, default=[-0.2, -0.1, 0.0, 0.1], metavar="X,X,...",
                    help="actuation offsets of --refpoint-2d [m] (default -0.2,-0.1,0,0.1)")
    args = ap.parse_args(argv)
    rules = args.rule or list(RULES)
    out = Path(args.out)
    fmu = _build(out / "fmu")
    mapping = load_mapping(MAPPING, ROOT)
    for label, params in VARIANTS.items():
        if args.variant and label.split()[0] not in args.variant:
            continue
        t0 = time.perf_counter()
        ident = identify_cabin(fmu, mapping=mapping, parameters=params, settle=2.0)
        if args.refpoint_scan or args.refpoint_2d:
            print(f"\n### {label}: {params}, rule poles about x_ref" + (" / heave sensed at x_sense" if
                  args.refpoint_2d else "") + " (in brackets: against Table I)")
            lines = _refpoint_scan(ident, Plant(fmu, str(MAPPING), params), out / label.split()[0], args.refpoints,
                                   args.actuation if args.refpoint_2d else None)
            print(f"({len(lines) - 2} runs, {time.perf_counter() - t0:.0f} s)")
            continue
        cands, notes = _candidates(ident, rules, args.extras)
        plant = Plant(fmu, str(MAPPING), params)
        key = label.split()[0]
        res = {name: evaluate_design(plant, ctl, out / key / name.replace(" ", "_")) for name, ctl in cands.items()}
        print(f"\n### {label}: {params}  ({time.perf_counter() - t0:.0f} s)")
        print("identified: " + ", ".join(f"{k} {v:.5g}" for k, v in ident.values().items())
              + (f"; {notes}" if notes else ""))
        print("\n".join(_table(res, rules + ([MOUNTS] if MOUNTS in res else []))))
        for name in res:
            print(f"{name}: constraints {constraints(res[name])}")
        cab = ident.params
        print("driver vertical acceleration per chassis pitch, 1.5-6 Hz (linear model, driver 0.3 m ahead of the "
              "CG): " + ", ".join(f"{name} {driver_pitch_transmission(design, cab):.1f}"
                                  for name, design in [("table1", CabinParameters())]
                                  + [(r, redesign(cab, rule=r)[0]) for r in rules]
                                  + [(MOUNTS, redesign(cab, x_sense=reference_points(cab, "mounts")[1])[0])])
              + " (m/s2)/rad")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
