"""``cosim linearize``: a continuous-time state-space model (A, B, C, D) of any FMU at an operating point.

The FMU is set up by cosim's own adapter (``cosim.me.fmu_adapter``: co-simulation, or Model Exchange
under the master's RK4), started with the given parameters and inputs, and stepped for ``settle``
seconds with the inputs held. Then one of four methods, the best the FMU allows (``method="auto"``):

* ``directional`` (Model Exchange with ``providesDirectionalDerivative(s)``): the Jacobians of the
  state derivatives and outputs with respect to states and inputs from the FMU's own directional
  derivatives, one seed per state and input. Exact up to the FMU's arithmetic.
* ``derivatives`` (Model Exchange without them): central finite differences of the state
  derivatives and outputs, states set with ``SetContinuousStates`` (and put back).
* ``states`` (co-simulation FMUs built by ``cosim.fmubuild``: the serialized FMU state publishes
  where the continuous states live): central differences of the one-step map
  x(t+h) = Phi(x(t), u) with the FMU state saved, perturbed and restored, then the exact
  zero-order-hold conversion to continuous time, [A B; 0 0] = logm([Ad Bd; 0 I]) / h.
* ``identification`` (any other co-simulation FMU): pulse responses, one +-delta pulse of one step
  per input (from a saved FMU state, or from a fresh instance when the FMU cannot save its state),
  sampled every ``id_step`` seconds, a minimal realisation by the eigensystem realisation algorithm
  (ERA, written out: ``_era``), then the same conversion to continuous time. The
  model has the states the chosen inputs excite and the chosen outputs see (a minimal realisation).

Each result says which method was used and how accurate it is: the finite-difference methods repeat
the computation with a ten times larger perturbation and report the largest relative change of the
poles (a step-size study); identification reports the Hankel singular value at the cut and how
well the model reproduces the measured pulse responses. ``directional`` needs no study.

Names may be an interface's (``mapping``): values are converted to the FMU's names and units on the
way in, and B, C, D are scaled so that the model is in interface units.
"""

from __future__ import annotations

import fnmatch
import itertools
import json
import math
from ctypes import POINTER, c_double, c_uint
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from .errors import CosimError

METHODS = ("auto", "directional", "derivatives", "states", "identification")
_NAMES = itertools.count(1)


@dataclass
class Linearization:
    """x' = A x + B u, y = C x + D u about an operating point (deviations from it)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: list[str]
    outputs: list[str]
    states: list[str]
    method: str
    accuracy: dict = field(default_factory=dict)
    operating_point: dict = field(default_factory=dict)
    fmu: str = ""

    def ss(self):
        """The model as a python-control ``StateSpace`` (continuous time)."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=self.inputs, outputs=self.outputs,
                          states=self.states or None)

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def modes(self) -> list[dict]:
        """Poles as natural frequency [Hz] and damping ratio, slowest first (complex pairs once)."""
        out = []
        for s in sorted(self.poles(), key=lambda p: (abs(p), -p.imag)):
            if s.imag < -1e-12 * max(1.0, abs(s)):
                continue
            wn = abs(s)
            out.append(dict(pole=complex(s), natural_hz=wn / (2 * math.pi),
                            damping=(-s.real / wn) if wn > 0 else float("nan"), oscillatory=bool(s.imag > 0)))
        return out

    def to_dict(self) -> dict:
        def m(a):
            return np.asarray(a).tolist()
        return dict(A=m(self.A), B=m(self.B), C=m(self.C), D=m(self.D), inputs=self.inputs, outputs=self.outputs,
                    states=self.states, method=self.method, accuracy=self.accuracy,
                    operating_point=self.operating_point, fmu=self.fmu,
                    poles=[[p.real, p.imag] for p in self.poles()])

    def save(self, path: str | Path) -> Path:
        """``.npz`` (matrices + a JSON ``meta`` entry) or ``.json`` (everything as lists)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {k: v for k, v in self.to_dict().items() if k not in ("A", "B", "C", "D")}
        if path.suffix == ".json":
            path.write_text(json.dumps(self.to_dict(), indent=1, default=str) + "\n")
        elif path.suffix == ".npz":
            np.savez(path, A=self.A, B=self.B, C=self.C, D=self.D, meta=json.dumps(meta, default=str))
        else:
            raise CosimError(f"{path}: write the model as .npz or .json")
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Linearization":
        path = Path(path)
        if path.suffix == ".json":
            d = json.loads(path.read_text())
        else:
            with np.load(path) as z:
                d = dict(json.loads(str(z["meta"])), A=z["A"], B=z["B"], C=z["C"], D=z["D"])
        A, B, C, D = (np.asarray(d[k], dtype=float) for k in ("A", "B", "C", "D"))
        return cls(A, B, C, D, inputs=d["inputs"], outputs=d["outputs"], states=d["states"], method=d["method"],
                   accuracy=d["accuracy"], operating_point=d["operating_point"], fmu=d["fmu"])


# ---------------------------------------------------------------------------------------------
# names: the FMU's own, or an interface's through a mapping
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Name:
    """One variable as the user names it: interface value = scale * fmu value + offset."""

    name: str
    target: str
    vr: int
    scale: float = 1.0
    offset: float = 0.0


def _resolve_names(info, mapping) -> dict[str, _Name]:
    """Every scalar Float64 / Real variable under the user's names (the mapping's aliases win over the
    FMU's names); arrays and Float32 are left out: get/set here move one float64 per value reference."""
    from .mapping import mapping_interface, resolve

    names = {n: _Name(n, n, v.value_reference) for n, v in info.variables.items() if _scalar_float64(v)}
    if mapping is None:
        return names
    interface = mapping_interface(mapping, mapping.path.parent if mapping.path else Path.cwd())
    res = resolve(mapping, info.variables, info.units, interface)
    problems = [p for p in res.problems if not p.startswith("missing")]   # a linearization may take a subset
    if problems:
        raise CosimError("; ".join(problems))
    aliases = res.aliases
    for alias, a in aliases.items():
        if _scalar_float64(a.target):
            names[alias] = _Name(alias, a.target.name, a.target.value_reference, a.scale, a.offset)
    return names


def _scalar_float64(v) -> bool:
    return v.type in ("Real", "Float64") and not v.is_array


def _select(patterns: Iterable[str] | None, candidates: list[str], what: str) -> list[str]:
    if not patterns:
        if not candidates:
            raise CosimError(f"the FMU has no scalar Float64/Real {what} to linearise "
                             "(arrays, Float32 and discrete types are left out)")
        return candidates
    out: list[str] = []
    for pat in patterns:
        hits = [c for c in candidates if fnmatch.fnmatchcase(c, pat)]
        if not hits:
            raise CosimError(f"--{what} {pat!r} matches no real {what[:-1]} of the FMU "
                             f"(known: {', '.join(candidates[:12])}{' ...' if len(candidates) > 12 else ''}; arrays, Float32 "
                             "and discrete types are left out)")
        out += [h for h in hits if h not in out]
    return out


# ---------------------------------------------------------------------------------------------
# the FMU session: the adapter for the lifecycle, fmpy's object for what the adapter does not do
# ---------------------------------------------------------------------------------------------

class _Session:
    """One started FMU instance. Every FMI call the adapter does not make itself is in this class,
    through the adapter's choke point (``FmuComponent.call``; a failing status raises SimulationError)."""

    def __init__(self, info, interface: str, start: dict[str, float], settle: float, step: float,
                 solver_step: float | None = None):
        from .me import AdapterOptions, fmu_adapter

        self.info = info
        self.comp: Any = fmu_adapter(f"lin{next(_NAMES)}", info, AdapterOptions(
            interface=interface, solver_step=solver_step, logging=False))
        self.me = interface == "me"
        self.fmi3 = info.fmi_version.startswith("3")
        self.time = 0.0
        self.step = step
        self.comp.instantiate(0.0, 1e9)
        try:
            self.comp.bind({}, {}, {})
            self.comp.set_start_values(start)
            self.comp.enter_initialization()
            self.comp.exit_initialization()
            self.advance(int(round(settle / step)) if settle > 0 else 0)
        except Exception:
            self.close()
            raise

    def advance(self, n: int, each: Callable[[int], None] | None = None) -> None:
        for k in range(n):
            self.comp.do_step(self.time, self.step)
            self.time += self.step
            if each is not None:
                each(k)

    # every call below goes through the adapter's FMI choke point (``comp.call``, cosim/fmi.py)
    def _fn(self, fmi2: str, fmi3: str) -> str:
        return fmi3 if self.fmi3 else fmi2

    def set(self, values: dict[int, float]) -> None:
        n = len(values)
        vrs, vals = (c_uint * n)(*values), (c_double * n)(*[float(v) for v in values.values()])
        self.comp.call(*((self._fn("fmi2SetReal", "fmi3SetFloat64"), vrs, n, vals) + ((n,) if self.fmi3 else ())))

    def get(self, vrs: list[int]) -> np.ndarray:
        n = len(vrs)
        out = np.zeros(n)
        if n:
            args = ((c_uint * n)(*vrs), n, out.ctypes.data_as(POINTER(c_double))) + ((n,) if self.fmi3 else ())
            self.comp.call(self._fn("fmi2GetReal", "fmi3GetFloat64"), *args)
        return out

    # -- FMU state (the adapter's FmuCalls, named as fmpy names them) --------------------------
    def save(self):
        return self.comp.fmu.getFMUstate()

    def restore(self, state) -> None:
        self.comp.fmu.setFMUstate(state)

    def serialize(self) -> bytes:
        f = self.comp.fmu
        st = f.getFMUstate()
        blob = f.serializeFMUstate(st)
        f.freeFMUstate(st)
        return blob

    def deserialize(self, blob: bytes) -> None:
        f = self.comp.fmu
        st = f.deSerializeFMUstate(blob)
        f.setFMUstate(st)
        f.freeFMUstate(st)

    # -- Model Exchange ------------------------------------------------------------------------
    def me_states(self) -> np.ndarray:
        x = np.zeros(self.comp.nx)
        self.comp.call(self._fn("fmi2GetContinuousStates", "fmi3GetContinuousStates"),
                       x.ctypes.data_as(POINTER(c_double)), x.size)
        return x

    def me_derivatives(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float)
        dx = np.zeros_like(x)
        self.comp.call(self._fn("fmi2SetContinuousStates", "fmi3SetContinuousStates"),
                       x.ctypes.data_as(POINTER(c_double)), x.size)
        self.comp.call(self._fn("fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives"),
                       dx.ctypes.data_as(POINTER(c_double)), dx.size)
        return dx

    def directional(self, unknowns: list[int], knowns: list[int], seed: list[float]) -> np.ndarray:
        nu, nk = len(unknowns), len(knowns)
        u, k = (c_uint * nu)(*unknowns), (c_uint * nk)(*knowns)
        dv, out = (c_double * nk)(*seed), np.zeros(nu)
        res = out.ctypes.data_as(POINTER(c_double))
        if self.fmi3:
            self.comp.call("fmi3GetDirectionalDerivative", u, nu, k, nk, dv, nk, res, nu)
        else:
            self.comp.call("fmi2GetDirectionalDerivative", u, nu, k, nk, dv, res)
        return out

    def close(self) -> None:
        self.comp.terminate()


def _capabilities(info) -> dict[str, bool]:
    """What the FMU declares, read from its modelDescription.xml (fmpy 0.3 drops FMI 3's plural
    ``providesDirectionalDerivatives``, so the attributes are read here)."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(info.path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    me, cs = root.find("ModelExchange"), root.find("CoSimulation")

    def flag(node, *names):
        return node is not None and any(node.get(n) in ("true", "1") for n in names)
    return dict(me=me is not None, cs=cs is not None,
                me_directional=flag(me, "providesDirectionalDerivative", "providesDirectionalDerivatives"),
                cs_state=flag(cs, "canGetAndSetFMUstate", "canGetAndSetFMUState"),
                fmubuild=(root.get("generationTool") or "").startswith("cabin-cosim cosim.fmubuild"))


def _choose(info, method: str) -> tuple[str, str]:
    """(method, adapter interface) for ``method`` ('auto' picks the best the FMU supports)."""
    cap = _capabilities(info)
    if method == "auto":
        if cap["me"] and cap["me_directional"]:
            method = "directional"
        elif cap["me"]:
            method = "derivatives"
        elif cap["fmubuild"] and cap["cs_state"]:
            method = "states"
        else:
            method = "identification"
    needs_me = method in ("directional", "derivatives")
    if needs_me and not cap["me"]:
        raise CosimError(f"--method {method} needs a Model Exchange FMU; {info.path.name} is co-simulation only "
                         "(use states or identification)")
    if method == "directional" and not cap["me_directional"]:
        raise CosimError(f"{info.path.name} does not provide directional derivatives (use --method derivatives)")
    if method == "states" and not (cap["fmubuild"] and cap["cs"] and cap["cs_state"]):
        raise CosimError(f"--method states needs a co-simulation FMU built by cosim.fmubuild (its FMU state "
                         f"publishes the continuous states); {info.path.name} is not: use identification")
    if method == "identification" and not cap["cs"]:
        method = "derivatives"
    return method, "me" if needs_me or not cap["cs"] else "cs"


# ---------------------------------------------------------------------------------------------
# the four methods; each returns (A, B, C, D, state names, accuracy) in the FMU's own units
# ---------------------------------------------------------------------------------------------

def _delta(values: np.ndarray, eps: float) -> np.ndarray:
    return eps * np.maximum(np.abs(values), 1.0)


def _me_states(info) -> tuple[list[int], list[int], list[str]]:
    """(state value references, derivative value references, state names) from the model structure."""
    ders = info.model_description.derivatives
    if not ders:
        return [], [], []
    states = [d.variable.derivative for d in ders]
    return ([s.valueReference for s in states], [d.variable.valueReference for d in ders], [s.name for s in states])


def _directional(s: _Session, u_vr, y_vr, eps) -> tuple:
    x_vr, dx_vr, names = _me_states(s.info)
    if len(x_vr) != s.comp.nx:
        raise CosimError(f"{s.info.path.name}: the model structure lists {len(x_vr)} state derivatives, the FMU "
                         f"has {s.comp.nx} states (use --method derivatives)")
    unknowns, knowns = dx_vr + y_vr, x_vr + u_vr
    J = np.column_stack([s.directional(unknowns, knowns, list(np.eye(len(knowns))[j]))
                         for j in range(len(knowns))]) if knowns else np.zeros((len(unknowns), 0))
    nx = len(x_vr)
    return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:], names, {"exact": "directional derivatives of the FMU"}


def _me_jacobian(s: _Session, u_vr, y_vr, u0, eps) -> np.ndarray:
    """[[A B]; [C D]] by central differences of the derivatives and outputs (states and inputs put back)."""
    x0 = s.me_states()
    z0 = np.r_[x0, u0]
    nx, cols = x0.size, []
    dz = _delta(z0, eps)
    for j in range(z0.size):
        pair = []
        for sign in (1.0, -1.0):
            z = z0.copy()
            z[j] += sign * dz[j]
            if u_vr:
                s.set(dict(zip(u_vr, z[nx:], strict=True)))
            pair.append(np.r_[s.me_derivatives(z[:nx]), s.get(y_vr)])
        cols.append((pair[0] - pair[1]) / (2 * dz[j]))
    if u_vr:
        s.set(dict(zip(u_vr, u0, strict=True)))
    s.me_derivatives(x0)
    return np.column_stack(cols) if cols else np.zeros((nx + len(y_vr), 0))


def _derivatives(s: _Session, u_vr, y_vr, u0, eps) -> tuple:
    nx = s.comp.nx
    J = _me_jacobian(s, u_vr, y_vr, u0, eps)
    acc = _study(J[:nx, :nx], _me_jacobian(s, u_vr, y_vr, u0, 10 * eps)[:nx, :nx], eps)
    _, _, names = _me_states(s.info)
    return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:], names if len(names) == nx else [], acc


def _study(A1: np.ndarray, A2: np.ndarray, eps: float) -> dict:
    """Largest relative change of the poles between perturbations eps and 10 eps."""
    p1, p2 = np.sort_complex(np.linalg.eigvals(A1)), np.sort_complex(np.linalg.eigvals(A2))
    rel = float(np.max(np.abs(p1 - p2) / np.maximum(np.abs(p1), 1e-9))) if p1.size else 0.0
    return {"perturbation": eps, "pole_change_at_10x_perturbation": rel}


def _d2c(Ad: np.ndarray, Bd: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold inverse: [A B; 0 0] h = logm([Ad Bd; 0 I])."""
    from scipy.linalg import logm

    n, m = Bd.shape
    M = np.block([[Ad, Bd], [np.zeros((m, n)), np.eye(m)]])
    L = logm(M)
    if np.max(np.abs(L.imag)) > 1e-6 * max(1.0, np.max(np.abs(L.real))):
        raise CosimError("the sampled model has poles on the negative real axis (no real continuous model); "
                         "use a smaller --step")
    L = L.real / h
    return L[:n, :n], L[:n, n:]


def _one_step_map(s: _Session, base: bytes, u_vr, y_vr, u0, eps):
    """Discrete [Ad Bd] of one communication step and the outputs' [C D] at the base point."""
    from .fmubuild.runner import FmuRunner

    x0 = FmuRunner.states_of(base)
    z0 = np.r_[x0, u0]
    nx, dz = x0.size, _delta(z0, eps)
    step_cols, out_cols = [], []
    for j in range(z0.size):
        nxt, out = [], []
        for sign in (1.0, -1.0):
            z = z0.copy()
            z[j] += sign * dz[j]
            s.deserialize(FmuRunner.with_states(base, z[:nx]))
            if u_vr:
                s.set(dict(zip(u_vr, z[nx:], strict=True)))
            out.append(s.get(y_vr))
            s.comp.do_step(s.time, s.step)
            nxt.append(FmuRunner.states_of(s.serialize()))
        step_cols.append((nxt[0] - nxt[1]) / (2 * dz[j]))
        out_cols.append((out[0] - out[1]) / (2 * dz[j]))
    s.deserialize(base)
    P, Q = np.column_stack(step_cols), np.column_stack(out_cols)
    return P[:, :nx], P[:, nx:], Q[:, :nx], Q[:, nx:]


def _states(s: _Session, u_vr, y_vr, u0, eps) -> tuple:
    from .fmubuild.runner import FmuRunner

    base = s.serialize()
    if FmuRunner.states_of(base).size == 0:
        raise CosimError(f"{s.info.path.name} publishes no continuous states (use --method identification)")
    Ad, Bd, C, D = _one_step_map(s, base, u_vr, y_vr, u0, eps)
    A, B = _d2c(Ad, Bd, s.step)
    Ad2 = _one_step_map(s, base, u_vr, y_vr, u0, 10 * eps)[0]
    acc = _study(A, _d2c(Ad2, Bd, s.step)[0], eps)
    acc["step"] = s.step
    names = [f"x{i}" for i in range(A.shape[0])]
    return A, B, C, D, names, acc


@dataclass(frozen=True)
class IdentificationOptions:
    """Pulse-response identification: sampling, window, pulse size, model order."""

    id_step: float = 5e-3       # sample the responses every id_step [s] (a multiple of the step)
    window: float = 1.0         # record this long after the pulse [s]
    blocks: int = 60            # block rows = columns of the Hankel matrix (at most half the samples)
    tolerance: float = 1e-6     # keep Hankel singular values above tolerance x the largest (balanced data)
    order: int | None = None    # or a fixed model order


def _pulse_responses(new_session, s: _Session, u_vr, y_vr, u0, eps, K: int, L: int):
    """Markov parameters (p, m, L+1) of the K-step-sampled responses to a one-step +-pulse per input.

    From a saved FMU state when the FMU can save it, else each run from a fresh instance (settled again).
    """
    base = s.save() if _capabilities(s.info)["cs_state"] else None
    t_base = s.time
    du = _delta(u0, eps)
    Y = np.zeros((len(y_vr), len(u_vr), L + 1))
    fresh = iter(range(10**9))
    for j in range(len(u_vr)):
        runs = []
        for sign in (1.0, -1.0):
            if base is not None:
                s.restore(base)
                s.time, run = t_base, s
            else:
                run = s if next(fresh) == 0 else new_session()
            rows = np.zeros((L + 1, len(y_vr)))
            run.set({u_vr[j]: u0[j] + sign * du[j]})
            rows[0] = run.get(y_vr)              # direct feedthrough, if the FMU updates outputs on a set
            run.advance(1)
            run.set({u_vr[j]: u0[j]})

            def sample(k, run=run, rows=rows):
                if (k + 2) % K == 0:
                    rows[(k + 2) // K] = run.get(y_vr)
            run.advance(L * K - 1, sample)
            runs.append(rows)
            if run is not s:
                run.close()
        Y[:, j, :] = ((runs[0] - runs[1]) / (2 * du[j])).T
    if base is not None:
        s.restore(base)
        s.time = t_base
    return Y


def _era(Y: np.ndarray, opts: IdentificationOptions):
    """Eigensystem realisation: (A', B', C, D, Hankel singular values, order) from Markov parameters (p, m, L+1).

    Written out rather than python-control's ``eigensys_realization``, which takes a full SVD of the
    Hankel matrix (minutes for 24 outputs x 6 inputs x 200 blocks; the economy SVD here takes ~1 s).
    """
    p, m, n1 = Y.shape
    k = min((n1 - 2) // 2, opts.blocks)
    H0 = np.block([[Y[:, :, 1 + i + j] for j in range(k)] for i in range(k)])
    H1 = np.block([[Y[:, :, 2 + i + j] for j in range(k)] for i in range(k)])
    U, S, Vt = np.linalg.svd(H0, full_matrices=False)
    r = min(opts.order or max(1, int(np.count_nonzero(S > opts.tolerance * S[0]))), S.size)
    Ur, Vr, sq = U[:, :r], Vt[:r].T, np.sqrt(S[:r])
    A = (Ur.T @ H1 @ Vr) / sq[:, None] / sq[None, :]
    return A, (sq[:, None] * Vr.T)[:, :m], (Ur * sq[None, :])[:p], Y[:, :, 0].copy(), S, r


def _identification(new_session, s: _Session, u_vr, y_vr, u0, eps, opts: IdentificationOptions) -> tuple:
    from scipy.linalg import expm

    K = max(1, int(round(opts.id_step / s.step)))
    L = max(8, int(round(opts.window / (K * s.step))))
    Y = _pulse_responses(new_session, s, u_vr, y_vr, u0, eps, K, L)
    # balance the Hankel matrix: every output and input channel to unit energy (units differ wildly)
    wy = np.sqrt((Y ** 2).sum(axis=(1, 2)))
    wu = np.sqrt((Y ** 2).sum(axis=(0, 2)))
    wy[wy == 0], wu[wu == 0] = 1.0, 1.0
    Ap, Bp, C, D, S, r = _era(Y / wy[:, None, None] / wu[None, :, None], opts)
    Bp, C, D = Bp * wu[None, :], wy[:, None] * C, wy[:, None] * D * wu[None, :]
    # sampled every K steps after a one-step pulse: A' = Ad^K, B' = Ad^(K-1) Bd
    A = _d2c(Ap, np.zeros((r, 0)), K * s.step)[0]
    h = s.step
    Phi = expm(np.block([[A, np.eye(r)], [np.zeros((r, 2 * r))]]) * h)
    B = np.linalg.solve(expm(A * (K - 1) * h) @ Phi[:r, r:], Bp)
    fit = _markov(Ap, Bp, C, D, L)
    err = float(np.linalg.norm(fit - Y) / max(float(np.linalg.norm(Y)), 1e-300))
    acc = {"order": r, "hankel_sv_kept_last": float(S[r - 1] / S[0]),
           "hankel_sv_first_dropped": float(S[r] / S[0]) if r < S.size else 0.0,
           "pulse_response_fit_error": err, "id_step": K * s.step, "window": L * K * s.step,
           "perturbation": eps}
    return A, B, C, D, [f"x{i}" for i in range(r)], acc


def _markov(A, B, C, D, L) -> np.ndarray:
    out = np.zeros((C.shape[0], B.shape[1], L + 1))
    out[:, :, 0] = D
    AkB = B
    for k in range(1, L + 1):
        out[:, :, k] = C @ AkB
        AkB = A @ AkB
    return out


# ---------------------------------------------------------------------------------------------
# the entry point
# ---------------------------------------------------------------------------------------------

def _to_fmu(n: _Name, value: float) -> float:
    return (float(value) - n.offset) / n.scale


def linearize(fmu: str | Path, *, inputs: Iterable[str] | None = None, outputs: Iterable[str] | None = None,
              parameters: dict | None = None, input_values: dict | None = None, settle: float = 0.0,
              step: float | None = None, method: str = "auto", eps: float = 1e-6, mapping=None,
              solver_step: float | None = None,
              identification: IdentificationOptions | None = None) -> Linearization:
    """Linearise ``fmu`` (path) about the state reached after ``settle`` seconds with inputs held.

    ``inputs``/``outputs``: names or globs (default: every real input / output). ``parameters`` and
    ``input_values`` are start values (interface units with a ``mapping``, a :class:`cosim.mapping.Mapping`).
    """
    from .fmu import load_fmu_info

    if method not in METHODS:
        raise CosimError(f"unknown method {method!r} (use {', '.join(METHODS)})")
    info = load_fmu_info(fmu)
    names = _resolve_names(info, mapping)
    by_causality = {c: [n for n, v in names.items() if info.variables[v.target].causality == c]
                    for c in ("input", "output")}
    u_names = _select(inputs, by_causality["input"], "inputs")
    y_names = _select(outputs, by_causality["output"], "outputs")
    start = _start_values(names, info, parameters, input_values)
    chosen, interface = _choose(info, method)
    h = step or (info.model_description.defaultExperiment.stepSize
                 if info.model_description.defaultExperiment and
                 info.model_description.defaultExperiment.stepSize else 1e-3)
    h = float(h)

    def new_session() -> _Session:
        return _Session(info, interface, start, settle, h, solver_step)

    s = new_session()
    try:
        u_vr = [names[n].vr for n in u_names]
        y_vr = [names[n].vr for n in y_names]
        u0 = s.get(u_vr)
        y0 = s.get(y_vr)
        if chosen == "directional":
            A, B, C, D, st, acc = _directional(s, u_vr, y_vr, eps)
        elif chosen == "derivatives":
            A, B, C, D, st, acc = _derivatives(s, u_vr, y_vr, u0, eps)
        elif chosen == "states":
            A, B, C, D, st, acc = _states(s, u_vr, y_vr, u0, eps)
        else:
            A, B, C, D, st, acc = _identification(new_session, s, u_vr, y_vr, u0, eps,
                                                  identification or IdentificationOptions())
        time = s.time
    finally:
        s.close()
    su = np.array([names[n].scale for n in u_names])
    sy = np.array([names[n].scale for n in y_names])
    op = dict(time=time, settle=settle, step=h,
              inputs={n: names[n].scale * v + names[n].offset for n, v in zip(u_names, u0, strict=True)},
              outputs={n: names[n].scale * v + names[n].offset for n, v in zip(y_names, y0, strict=True)},
              start_values={k: v for k, v in (parameters or {}).items()} | dict(input_values or {}))
    return Linearization(A=A, B=B / su, C=sy[:, None] * C, D=sy[:, None] * D / su, inputs=u_names, outputs=y_names,
                         states=st, method=chosen, accuracy=acc, operating_point=op, fmu=str(fmu))


def variable_names(fmu: str | Path, mapping=None) -> dict[str, str]:
    """Real variables under the user's names (an interface's through ``mapping``) -> their causality."""
    from .fmu import load_fmu_info

    info = load_fmu_info(fmu)
    return {n: info.variables[v.target].causality for n, v in _resolve_names(info, mapping).items()}


def held_outputs(fmu: str | Path, outputs: Iterable[str], *, parameters: dict | None = None,
                 input_values: dict | None = None, settle: float = 0.0, step: float | None = None,
                 mapping=None) -> dict[str, float]:
    """Output values after ``settle`` seconds with the inputs held (the user's names and units)."""
    from .fmu import load_fmu_info

    info = load_fmu_info(fmu)
    names = _resolve_names(info, mapping)
    missing = [n for n in outputs if n not in names]
    if missing:
        raise CosimError(f"{Path(fmu).name} has no output {', '.join(map(repr, missing))}")
    _, interface = _choose(info, "auto")
    s = _Session(info, interface, _start_values(names, info, parameters, input_values), settle,
                 float(step or 1e-3))
    try:
        values = s.get([names[n].vr for n in outputs])
    finally:
        s.close()
    return {n: names[n].scale * v + names[n].offset for n, v in zip(outputs, values, strict=True)}


def _start_values(names: dict[str, _Name], info, parameters: dict | None, input_values: dict | None) -> dict:
    """Start values by the FMU's own names, converted from the user's names and units."""
    out: dict[str, object] = {}
    for what, values in (("parameter", parameters), ("input", input_values)):
        for key, value in (values or {}).items():
            n = names.get(key)
            if n is None:
                if key in info.variables:   # an Integer/Boolean parameter: no conversion
                    out[key] = value
                    continue
                raise CosimError(f"--{'set' if what == 'parameter' else 'input'} {key}: the FMU has no such "
                                 f"variable (check the name{' and the mapping' if len(names) > len(info.variables) else ''})")
            if what == "input" and info.variables[n.target].causality != "input":
                raise CosimError(f"--input {key}: {n.target!r} is not an input of the FMU (use --set for parameters)")
            out[n.target] = _to_fmu(n, value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
                else value
    return out


# ---------------------------------------------------------------------------------------------
# text, plots and the command line
# ---------------------------------------------------------------------------------------------

def summary(lin: Linearization) -> str:
    """What a user reads: method, accuracy, size and the poles as frequency / damping."""
    acc = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in lin.accuracy.items())
    lines = [f"{Path(lin.fmu).name}: {len(lin.states)} states, {len(lin.inputs)} inputs, {len(lin.outputs)} outputs "
             f"at t = {lin.operating_point.get('time', 0.0):g} s",
             f"method       {lin.method} ({acc})", "",
             f"{'pole':>28}  {'f_n [Hz]':>10}  {'zeta':>7}  {'tau [s]':>9}"]
    for m in lin.modes():
        p = m["pole"]
        pole = f"{p.real:.5g} {'+-' if m['oscillatory'] else '  '} {abs(p.imag):.5g}j" if m["oscillatory"] \
            else f"{p.real:.5g}"
        tau = f"{-1.0 / p.real:9.4g}" if p.real < 0 else "unstable" if p.real > 0 else "      inf"
        lines.append(f"{pole:>28}  {m['natural_hz']:10.4f}  {m['damping']:7.4f}  {tau:>9}")
    return "\n".join(lines)


def bode_png(lin: Linearization, path: str | Path, pairs: list[tuple[str, str]] | None = None) -> Path:
    """Bode plots (magnitude and phase, 0.1-100 Hz) of the chosen input -> output pairs (default: all)."""
    import matplotlib

    matplotlib.use("Agg")
    import control
    import matplotlib.pyplot as plt

    pairs = pairs or [(u, y) for u in lin.inputs for y in lin.outputs]
    f = np.logspace(-1, 2, 400)
    resp = control.frequency_response(lin.ss(), 2 * np.pi * f)
    H = np.asarray(resp.complex).reshape(len(lin.outputs), len(lin.inputs), f.size)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for u, y in pairs:
        h = H[lin.outputs.index(y), lin.inputs.index(u)]
        if not np.any(np.abs(h) > 0):
            continue
        ax_m.loglog(f, np.abs(h), label=f"{u} -> {y}")
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(h))))
    ax_m.set_ylabel("|H| (model units)")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    if len(pairs) <= 12:
        ax_m.legend(fontsize=7)
    ax_m.set_title(f"{Path(lin.fmu).name} ({lin.method})")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _parse_values(items: list[str], flag: str) -> dict[str, object]:
    import tomllib

    out: dict[str, object] = {}
    for item in items or []:
        if "=" not in item:
            raise CosimError(f"{flag} {item!r}: write it as NAME=VALUE")
        name, text = item.split("=", 1)
        try:
            out[name.strip()] = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise CosimError(f"{flag} {item!r}: {text.strip()!r} is not a number or true/false") from None
    return out


def _names(items: list[str] | None) -> list[str] | None:
    return [n.strip() for item in items for n in item.split(",") if n.strip()] if items else None


def cmd_linearize(args) -> int:
    from .mapping import load_mapping
    from .system import BUILTIN_PREFIX, resolve_builtin

    fmu = resolve_builtin(args.fmu[len(BUILTIN_PREFIX):], args.fmi_version) if args.fmu.startswith(BUILTIN_PREFIX) \
        else Path(args.fmu)
    if not Path(fmu).exists():
        raise CosimError(f"FMU not found: {fmu}")
    mapping = load_mapping(args.mapping, Path.cwd()) if args.mapping else None
    opts = IdentificationOptions(id_step=args.id_step, window=args.window, order=args.order)
    lin = linearize(fmu, inputs=_names(args.inputs), outputs=_names(args.outputs),
                    parameters=_parse_values(args.set, "--set"), input_values=_parse_values(args.input, "--input"),
                    settle=args.settle, step=args.step, method=args.method, eps=args.eps, mapping=mapping,
                    identification=opts)
    print(summary(lin))
    if args.out:
        print(f"model written to {lin.save(args.out)}")
    if args.bode:
        print(f"Bode plots written to {bode_png(lin, args.bode)}")
    return 0


def register(sub) -> None:
    """The ``cosim linearize`` subcommand (registered by cosim/cli.py)."""
    p = sub.add_parser("linearize", help="state-space model (A, B, C, D) of an FMU at an operating point",
                       description="Linearise an FMU after a settle time with inputs held: directional derivatives "
                                   "or finite differences (Model Exchange), FMU-state perturbation (our co-simulation "
                                   "FMUs) or pulse-response identification (any co-simulation FMU). Prints the poles.")
    p.add_argument("fmu", help="path to the .fmu, or builtin:NAME")
    p.add_argument("--fmi-version", default="2.0", help="variant of a builtin FMU (2.0 or 3.0)")
    p.add_argument("--mapping", metavar="FILE", help="mapping file: use an interface's names and units")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="parameter value (repeatable)")
    p.add_argument("--input", action="append", default=[], metavar="NAME=VALUE",
                   help="input value at the operating point, held during the settle time (repeatable)")
    p.add_argument("--inputs", action="append", metavar="GLOB", help="inputs of the model (default: all real inputs)")
    p.add_argument("--outputs", action="append", metavar="GLOB", help="outputs of the model (default: all real outputs)")
    p.add_argument("--settle", type=float, default=0.0, metavar="S", help="simulate this long before linearising [s]")
    p.add_argument("--step", type=float, help="communication step [s] (default: the FMU's default experiment, else 1 ms)")
    p.add_argument("--method", choices=METHODS, default="auto")
    p.add_argument("--eps", type=float, default=1e-6, help="relative perturbation of states and inputs (default 1e-6)")
    p.add_argument("--id-step", type=float, default=5e-3, help="identification: sampling of the pulse responses [s]")
    p.add_argument("--window", type=float, default=1.0, help="identification: length of the pulse responses [s]")
    p.add_argument("--order", type=int, help="identification: model order (default: from the Hankel singular values)")
    p.add_argument("-o", "--out", metavar="FILE", help="write the model as .npz or .json")
    p.add_argument("--bode", metavar="PNG", help="write Bode plots of every input -> output pair")
    p.set_defaults(func=cmd_linearize)
