"""A model directory as data: its variable table (``variables.py``) and the C sources that implement it.

``variables.py`` module attributes (only ``IDENTIFIER`` and ``VARIABLES`` are required):

=====================  =====================================================================
``IDENTIFIER``         C identifier: the FMU's modelIdentifier and library name
``DESCRIPTION``        one line for the model description
``VARIABLES``          the table: :func:`Real` / :func:`Integer` / :func:`Boolean` rows
``INTERFACES``         ``("cs",)`` (default, co-simulation: ``model_step``) or ``("me",)``
                       (Model Exchange: derivative variables, the importer integrates)
``INTERNAL_STEP``      name of the Real parameter [s] holding the fixed internal substep
                       (co-simulation); None: one ``model_step`` per communication step
``COMMUNICATION_STEP`` ``"any"`` (default): any step, integer multiples of the internal step as
                       that many substeps, others with a last shorter substep;
                       ``"internal"``: only steps equal to the internal step (a sampled system)
``HOOKS``              optional C functions the model implements (see :data:`HOOKS`)
``TOKEN``              ``"build"`` (default: the instantiation token is the source hash) or
                       ``"resources"`` (one binary for many archives, each with its own token in
                       ``resources/instantiationToken.txt``)
``DEFAULT_EXPERIMENT`` ``dict(startTime=..., stopTime=..., stepSize=...)``
``SOURCES``            C/H files of the model (default: every ``*.c`` / ``*.h`` in the directory)
=====================  =====================================================================
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import CosimError
from .variables import Var

INTERFACES = ("cs", "me")
COMMUNICATION_STEPS = ("any", "internal")
TOKENS = ("build", "resources")
#: hook name -> (interfaces it applies to, what the model then implements)
HOOKS = {
    "exit_init": (("cs", "me"), "int model_exit_init(ModelContext *)"),
    "begin_step": (("cs",), "int model_begin_step(ModelContext *, double communication_step)"),
    "instantiate": (("cs", "me"), "int model_instantiate(ModelContext *) and void model_free(ModelContext *)"),
    "dynamic_outputs": (("cs", "me"), "size_t model_dynamic_count(const ModelContext *) and "
                                      "double *model_dynamic_values(ModelContext *)"),
    "completed_step": (("me",), "int model_completed_step(ModelContext *)"),
}
#: file names the toolchain writes next to the model's sources
RESERVED = frozenset({"fmi_glue.c", "model_api.h", "model_vars.h", "model_vars.c", "fmi_config.h"})


@dataclass(frozen=True)
class ModelSpec:
    """A loaded model directory: its table and the C sources that implement it."""

    directory: Path
    identifier: str
    description: str
    variables: tuple[Var, ...]
    sources: tuple[Path, ...]  # the model's own .c and .h files
    hooks: tuple[str, ...] = ()
    default_experiment: dict = field(default_factory=dict)
    interfaces: tuple[str, ...] = ("cs",)
    internal_step: str | None = None
    communication_step: str = "any"
    token: str = "build"
    #: Real outputs known only per archive (``dynamic_outputs`` hook): in the model description,
    #: not in the compiled table; value references follow the table's.
    dynamic: tuple[Var, ...] = ()

    @property
    def c_sources(self) -> list[Path]:
        return [p for p in self.sources if p.suffix == ".c"]

    @property
    def all_variables(self) -> tuple[Var, ...]:
        """The table's variables, then the dynamic ones: value references 1, 2, ..."""
        return self.variables + self.dynamic

    def vr(self, name: str) -> int:
        for i, v in enumerate(self.all_variables, start=1):
            if v.name == name:
                return i
        raise KeyError(name)

    def var(self, name: str) -> Var:
        return self.all_variables[self.vr(name) - 1]

    @property
    def derivatives(self) -> list[Var]:
        """The derivative variables, in table order: the order of the continuous states."""
        return [v for v in self.variables if v.derivative is not None]

    @property
    def states(self) -> list[Var]:
        return [self.var(d.derivative) for d in self.derivatives if d.derivative is not None]

    @property
    def event_indicators(self) -> list[Var]:
        return [v for v in self.variables if v.event_indicator]

    @property
    def fixed_internal_step(self) -> float | None:
        """The internal step with the default parameters (FMI 3 ``fixedInternalStepSize``)."""
        if self.internal_step is None:
            return None
        start = self.var(self.internal_step).start
        return None if start is None else float(start)

    def with_dynamic_outputs(self, outputs: list[Var]) -> "ModelSpec":
        """This model with the per-archive outputs of its ``dynamic_outputs`` hook."""
        if "dynamic_outputs" not in self.hooks:
            raise CosimError(f"model {self.identifier}: dynamic outputs need HOOKS = ('dynamic_outputs', ...)")
        return replace(self, dynamic=tuple(outputs))


def _import_table(model_dir: Path):
    table = model_dir / "variables.py"
    if not table.is_file():
        raise CosimError(f"{model_dir}: no variables.py; a model directory needs variables.py and its C file(s)")
    mod_name = f"_cosim_model_table_{abs(hash(str(model_dir)))}"
    spec = importlib.util.spec_from_file_location(mod_name, table)
    if spec is None or spec.loader is None:
        raise CosimError(f"{table}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:   # a table is user code: report where it failed
        raise CosimError(f"{table}: {type(exc).__name__}: {exc}") from exc
    finally:
        sys.modules.pop(mod_name, None)
    return module


def _sources(model_dir: Path, names, problems: list[str]) -> tuple[Path, ...]:
    if names is None:
        sources = sorted(p for p in model_dir.iterdir() if p.suffix in (".c", ".h") and p.is_file())
    else:
        sources = [model_dir / n for n in names]
        problems.extend(f"source {p} does not exist" for p in sources if not p.is_file())
    problems.extend(f"source name {p.name} is reserved by the toolchain" for p in sources if p.name in RESERVED)
    if not any(p.suffix == ".c" for p in sources):
        problems.append("no C source file (model.c) found")
    return tuple(sources)


def _check_variables(variables: tuple[Var, ...], problems: list[str]) -> None:
    if not variables:
        problems.append("VARIABLES is empty")
    seen: set[str] = set()
    c_names: set[str] = set()
    for v in variables:
        problems.extend(v.check())
        if v.name in seen:
            problems.append(f"{v.name}: duplicate name")
        if v.c_name in c_names and v.name not in seen:
            problems.append(f"{v.name}: its C name {v.c_name} clashes with another variable")
        seen.add(v.name)
        c_names.add(v.c_name)
    names = {v.name: v for v in variables}
    states = [v.derivative for v in variables if v.derivative is not None]
    for s in states:
        state = names.get(s)
        if state is None or state.type != "Real" or state.variability != "continuous":
            problems.append(f"der({s}): {s!r} is not a continuous Real variable of the table")
        elif state.derivative is not None:
            problems.append(f"der({s}): {s!r} is itself a derivative")
        elif state.start is None:
            problems.append(f"{s}: a continuous state needs a start value (initial='exact')")
    problems.extend(f"{s}: more than one derivative" for s in set(states) if states.count(s) > 1)
    for v in variables:
        for d in v.dependencies or ():
            if names.get(d) is None or names[d].causality != "input":
                problems.append(f"{v.name}: dependency {d!r} is not an input of the table")


def _check_interfaces(spec: ModelSpec, problems: list[str]) -> None:
    if not spec.interfaces or any(i not in INTERFACES for i in spec.interfaces) or len(set(spec.interfaces)) != \
            len(spec.interfaces) or set(spec.interfaces) == {"cs", "me"}:
        problems.append(f"INTERFACES = {spec.interfaces!r}: use ('cs',) or ('me',)")
        return
    for h in spec.hooks:
        if h not in HOOKS:
            problems.append(f"unknown hook {h!r} (known: {', '.join(HOOKS)})")
        elif not set(spec.interfaces) & set(HOOKS[h][0]):
            problems.append(f"hook {h!r} applies to {'/'.join(HOOKS[h][0])} models only")
    if "me" in spec.interfaces and spec.internal_step is not None:
        problems.append("INTERNAL_STEP applies to co-simulation models only (Model Exchange: the importer steps)")
    if "cs" in spec.interfaces and (spec.derivatives or spec.event_indicators):
        problems.append("derivative= and event_indicator= apply to Model Exchange models (INTERFACES = ('me',))")


def _check_steps(spec: ModelSpec, problems: list[str]) -> None:
    if spec.communication_step not in COMMUNICATION_STEPS:
        problems.append(f"COMMUNICATION_STEP = {spec.communication_step!r}: use 'any' or 'internal'")
    if spec.token not in TOKENS:
        problems.append(f"TOKEN = {spec.token!r}: use 'build' or 'resources'")
    if spec.internal_step is not None:
        v = next((x for x in spec.variables if x.name == spec.internal_step), None)
        if v is None or v.type != "Real" or v.causality != "parameter" or v.unit != "s":
            problems.append(f"INTERNAL_STEP = {spec.internal_step!r}: needs a Real parameter with unit 's'")
        elif v.start is None or not v.start > 0:
            problems.append(f"{v.name}: the internal step needs a start value > 0")
    if spec.communication_step == "internal":
        if spec.internal_step is None:
            problems.append("COMMUNICATION_STEP = 'internal' needs INTERNAL_STEP")
        step = spec.default_experiment.get("stepSize")
        if step is not None and spec.fixed_internal_step is not None and step != spec.fixed_internal_step:
            problems.append(f"DEFAULT_EXPERIMENT stepSize {step} differs from the only accepted step "
                            f"{spec.internal_step} = {spec.fixed_internal_step}")


def load_model(model_dir: Path) -> ModelSpec:
    """Import ``model_dir/variables.py`` and check the table; raise CosimError listing problems."""
    model_dir = Path(model_dir).resolve()
    module = _import_table(model_dir)
    problems: list[str] = []
    if hasattr(module, "VARIABLE_COMMUNICATION_STEP"):
        problems.append("VARIABLE_COMMUNICATION_STEP is replaced by COMMUNICATION_STEP = 'internal' (or 'any')")
    identifier = getattr(module, "IDENTIFIER", None)
    if not isinstance(identifier, str) or not identifier.isidentifier():
        problems.append("IDENTIFIER must be a C identifier (the model identifier of the FMU)")
    variables = tuple(getattr(module, "VARIABLES", ()))
    _check_variables(variables, problems)
    spec = ModelSpec(model_dir, str(identifier), str(getattr(module, "DESCRIPTION", identifier)), variables,
                     _sources(model_dir, getattr(module, "SOURCES", None), problems),
                     tuple(getattr(module, "HOOKS", ())), dict(getattr(module, "DEFAULT_EXPERIMENT", {})),
                     tuple(getattr(module, "INTERFACES", ("cs",))), getattr(module, "INTERNAL_STEP", None),
                     getattr(module, "COMMUNICATION_STEP", "any"), getattr(module, "TOKEN", "build"))
    if not problems:
        _check_interfaces(spec, problems)
        _check_steps(spec, problems)
    if problems:
        raise CosimError(f"model {model_dir}: " + "; ".join(problems))
    return spec
