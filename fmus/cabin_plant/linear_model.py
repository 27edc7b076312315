"""Independent linear model of the cabin plant (matrix form, written separately from model.c).

It assembles M, C, K from element influence vectors (a relative displacement delta = a . q gives
K += k a a^T) around static equilibrium, adds the cab's inverted-pendulum term -m g h of the
paper's T matrix, and the four first-order actuator lags. With ``cab_warp`` the cab's corner
vectors also carry the warp coordinate (corners move +-(b_l + b_r)/4 per radian of twist, fl and rr
against fr and rl) and the warp has its own structural stiffness and damping; without it the warp
coordinate is a free, unexcited unit mass (two zero eigenvalues), as the FMU's frozen state.
Used to check the FMU's linearised eigenfrequencies and to document the modes
(``python -m fmus.cabin_plant.linear_model``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COORDS = ("chassis heave", "chassis pitch", "front frame roll", "rear frame roll", "frame bending",
          "front axle heave", "front axle roll", "rear axle heave", "rear axle roll",
          "cabin heave", "cabin roll", "cabin pitch", "middle frame roll", "cabin warp")
NQ = len(COORDS)
(ZC, THC, PHF, PHR, BEND, ZAF, PHAF, ZAR, PHAR, ZS, PHS, THS, PHM, WARP) = range(NQ)
CONFIGURATIONS = {"steel": 1, "air": 2, "active": 3}


def default_parameters() -> dict:
    """Parameter defaults from the plant's variable table."""
    from cosim.fmubuild import load_model

    spec = load_model(Path(__file__).resolve().parent)
    return {v.name: v.start for v in spec.variables if v.causality == "parameter"}


def _e(i: int) -> np.ndarray:
    a = np.zeros(NQ)
    a[i] = 1.0
    return a


def _frame(x: float, y: float, section: int, psi: float) -> np.ndarray:
    return _e(ZC) - x * _e(THC) + y * _e(section) + psi * _e(BEND)


def corner_geometry(p: dict):
    """Corner positions relative to S (x, y) and mount stations on the frame."""
    xc = np.array([p["cab_lf"], p["cab_lf"], -p["cab_lr"], -p["cab_lr"]])
    yc = np.array([p["cab_bl"], -p["cab_br"], p["cab_bl"], -p["cab_br"]])
    x_s = p["chassis_cg_behind_front_axle"] - p["cab_S_behind_front_axle"]
    psi = np.array([p["bending_shape_cab_front"]] * 2 + [p["bending_shape_cab_rear"]] * 2)
    return xc, yc, x_s + xc, psi


def static_corner_loads(p: dict) -> np.ndarray:
    """Closed form for a laterally symmetric cab: heave splits l_r : l_f front/rear (docs/assumptions.md §1.2)."""
    mg = p["cab_mass"] * p["gravity"]
    L = p["cab_lf"] + p["cab_lr"]
    front, rear = mg * p["cab_lr"] / (2 * L), mg * p["cab_lf"] / (2 * L)
    return np.array([front, front, rear, rear])


def warp_shape(p: dict) -> np.ndarray:
    """Corner displacement per radian of cab warp (fl, fr, rl, rr): the no-warp pattern of paper eq. 9."""
    return 0.25 * (p["cab_bl"] + p["cab_br"]) * np.array([1.0, -1.0, -1.0, 1.0])


def warp_from_strokes(p: dict, strokes: np.ndarray, mounts: np.ndarray) -> np.ndarray:
    """Cab warp from the corner strokes and the frame heights at the mounts (both (..., 4)).

    The rigid-body part of the cab corners is orthogonal to the warp pattern, so projecting the
    corner heights (stroke + mount) onto it leaves the warp alone.
    """
    e = warp_shape(p)
    return (np.asarray(strokes) + np.asarray(mounts)) @ e / (e @ e)


def corner_rates(p: dict) -> tuple[float, float, float, bool]:
    cfg = int(p["configuration"])
    if cfg == 1:
        return p["steel_spring_rate"], p["steel_damper_rate"], p["cab_stabiliser_rate"], False
    if cfg == 2:
        return p["air_spring_rate"], p["air_damper_rate"], p["cab_stabiliser_rate"], False
    return p["active_spring_rate"], p["active_damper_rate"], 0.0, True


def matrices(p: dict):
    """Return M, C, K (14x14) and B (14x4: actuator forces -> generalised forces)."""
    M = np.diag([p["chassis_mass"], p["chassis_Jy"], p["chassis_Jx_front"], p["chassis_Jx_rear"],
                 p["frame_bending_modal_mass"], p["front_axle_mass"], p["front_axle_Jx"],
                 p["rear_axle_mass"], p["rear_axle_Jx"], p["cab_mass"], p["cab_Jx"], p["cab_Jy"],
                 p["chassis_Jx_middle"], p["cab_warp_inertia"] if p.get("cab_warp") else 1.0])
    K = np.zeros((NQ, NQ))
    C = np.zeros((NQ, NQ))

    def element(a, k, c=0.0):
        K[:] += k * np.outer(a, a)
        C[:] += c * np.outer(a, a)

    cs, ds, kstab, _ = corner_rates(p)
    xc, yc, xm, psi = corner_geometry(p)
    B = np.zeros((NQ, 4))
    a_corner = []
    warp = bool(p.get("cab_warp"))
    ew = warp_shape(p)
    for i in range(4):
        section = PHF if i < 2 else PHM  # front mounts on the front section, rear on the middle
        a = _e(ZS) + yc[i] * _e(PHS) - xc[i] * _e(THS) - _frame(xm[i], yc[i], section, psi[i])
        if warp:
            a = a + ew[i] * _e(WARP)
        a_corner.append(a)
        element(a, cs, ds)
        B[:, i] = a  # actuator force: + on the cab corner, reaction on the frame mount
    if kstab:
        track = p["cab_bl"] + p["cab_br"]
        element((a_corner[0] - a_corner[1]) / track, kstab)
    # inverted pendulum of T: h*phi and h*theta times the static corner loads (sum m g)
    mgh = p["cab_mass"] * p["gravity"] * p["cab_h"]
    K[PHS, PHS] -= mgh
    K[THS, THS] -= mgh
    x_fa = p["chassis_cg_behind_front_axle"]
    for front in (True, False):
        pre = "front" if front else "rear"
        xa = x_fa if front else x_fa - p["wheelbase"]
        sec, za, pa = (PHF, ZAF, PHAF) if front else (PHR, ZAR, PHAR)
        psi_a = p[f"bending_shape_{pre}_axle"]
        for sign in (1.0, -1.0):
            y = sign * p[f"{pre}_spring_spacing"] / 2
            element(_frame(xa, y, sec, psi_a) - (_e(za) + y * _e(pa)), p[f"{pre}_spring_rate"],
                    p[f"{pre}_damper_rate"])
            yt = sign * p[f"{pre}_track"] / 2
            element(_e(za) + yt * _e(pa), p[f"{pre}_tyre_rate"], p[f"{pre}_tyre_damping"])
        element(_e(sec) - _e(pa), p[f"{pre}_antiroll_rate"])
    element(_e(PHF) - _e(PHM), p["frame_torsion_stiffness_front"], p["frame_torsion_damping"])
    element(_e(PHM) - _e(PHR), p["frame_torsion_stiffness_rear"], p["frame_torsion_damping"])
    wb = 2 * np.pi * p["frame_bending_frequency"]
    mb = p["frame_bending_modal_mass"]
    element(_e(BEND), mb * wb**2, 2 * p["frame_bending_damping_ratio"] * mb * wb)
    if warp:
        kw, jw = p["cab_warp_stiffness"], p["cab_warp_inertia"]
        element(_e(WARP), kw, 2 * p["cab_warp_damping_ratio"] * np.sqrt(kw * jw))
    return M, C, K, B


def state_matrix(p: dict) -> np.ndarray:
    """A of x' = A x with x = [q (14), q' (14), actuator forces (4)], the FMU's state order."""
    M, C, K, B = matrices(p)
    Mi = np.linalg.inv(M)
    tau = 1.0 / (2 * np.pi * p["actuator_bandwidth"])
    A = np.zeros((2 * NQ + 4, 2 * NQ + 4))
    A[:NQ, NQ:2 * NQ] = np.eye(NQ)
    A[NQ:2 * NQ, :NQ] = -Mi @ K
    A[NQ:2 * NQ, NQ:2 * NQ] = -Mi @ C
    A[NQ:2 * NQ, 2 * NQ:] = Mi @ B
    A[2 * NQ:, 2 * NQ:] = -np.eye(4) / tau
    return A


def modes(p: dict | None = None, **overrides) -> list[dict]:
    """Oscillatory modes sorted by frequency: natural and damped frequency, damping ratio, and
    the coordinate with the largest kinetic-energy share (the mode's label)."""
    p = dict(default_parameters() if p is None else p, **overrides)
    M, _, _, _ = matrices(p)
    A = state_matrix(p)
    lam, vec = np.linalg.eig(A)
    out: list[dict] = []
    for k in np.argsort(np.abs(lam)):
        s = lam[k]
        if s.imag <= 1e-9:
            continue
        vel = vec[NQ:2 * NQ, k]
        ke = np.real(np.diag(M) * np.abs(vel) ** 2)
        label = COORDS[int(np.argmax(ke))]
        if label.endswith("frame roll"):  # sections in phase: chassis roll; else frame torsion
            rolls = vec[[PHF, PHM, PHR], k]
            twist = np.abs(rolls - rolls.mean()).sum() / np.abs(rolls).sum()
            label = "frame torsion" if twist > 0.5 else "chassis roll"
            if label == "frame torsion":
                label += " 1" if not any(m["label"] == "frame torsion 1" for m in out) else " 2"
        out.append(dict(natural_hz=abs(s) / (2 * np.pi), damped_hz=s.imag / (2 * np.pi),
                        damping_ratio=-s.real / abs(s), label=label, eigenvalue=complex(s)))
    return out


def _table(config: str, **overrides) -> str:
    rows = [f"| {m['label']} | {m['natural_hz']:.2f} | {m['damped_hz']:.2f} | {m['damping_ratio']:.3f} |"
            for m in modes(configuration=CONFIGURATIONS[config], **overrides)]
    extra = "".join(f", {k} = {str(v).lower()}" for k, v in overrides.items())
    return "\n".join([f"**{config}** (configuration = {CONFIGURATIONS[config]}{extra})", "",
                      "| dominant coordinate | f_n [Hz] | f_d [Hz] | zeta |", "|---|---:|---:|---:|", *rows, ""])


if __name__ == "__main__":
    import sys

    flags = {"cab_warp": True} if "--cab-warp" in sys.argv[1:] else {}
    for c in CONFIGURATIONS:
        print(_table(c, **flags))
