"""Exception types whose message is meant for the user, not a traceback."""

from __future__ import annotations


def a(word: str) -> str:
    """``word`` with its indefinite article, for messages: "an input", "an output", "a parameter"."""
    return f"{'an' if word[:1].lower() in 'aeio' else 'a'} {word}"


class CosimError(Exception):
    """A problem the user can fix (bad input, bad FMU, bad system file).

    The CLI prints ``error: <message>`` on one line and exits with code 2.
    """

    exit_code = 2


class CosimWarning(UserWarning):
    """A system the standard allows but that often gives a wrong answer (a source's unit its target does not
    declare, a scale that repeats the unit conversion). Validation issues it with
    :func:`warnings.warn` and keeps it in ``ResolvedSystem.warnings`` and the result's sidecar; the CLI
    prints it as one ``warning:`` line on stderr."""


class ValidationError(CosimError):
    """Several problems found at once (validation reports everything, not just the first)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems) if self.problems else "invalid input")

    def __str__(self) -> str:  # one problem per line when printed
        return "\n".join(self.problems)


class SimulationError(CosimError):
    """The run started but a component failed (error status, NaN output, crash, hang).

    Results up to the failure are kept; the sidecar marks the run incomplete.
    """

    def __init__(self, message: str, *, component: str | None = None, time: float | None = None,
                 step: int | None = None, result_path: str | None = None):
        self.component = component
        self.time = time
        self.step = step
        self.result_path = result_path
        super().__init__(message)


class TerminationRequested(Exception):
    """A component asked to end the simulation (FMI 2 Discard + fmi2Terminated, FMI 3 terminateSimulation).

    Not an error: adapters raise it from ``do_step`` after the step completed and its outputs are
    valid; the master records the last row, marks the run complete with
    ``terminated: {component, time, reason}`` and exits 0 with a one-line note.
    """

    def __init__(self, component: str, time: float, reason: str = ""):
        self.component = component
        self.time = time
        self.reason = reason
        super().__init__(f"component {component!r} ended the simulation at t={time:.6g} s"
                         + (f": {reason}" if reason else ""))
