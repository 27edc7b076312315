"""Properties of the comparison tube: wider margins never turn a pass into a fail, and a result that
lies in the tube (the reference itself, or the reference moved by at most the value margin) passes.

References and results are arbitrary: non-decreasing times with repeated stamps (events), values
over many orders of magnitude, different grids and lengths.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.compare import TubeOptions, compare_signals

PROPERTY = settings(max_examples=300, deadline=None)
# reference time stamps a few ulp apart make np.interp's slope overflow: a numpy warning, the verdicts still hold
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                                        "ignore:invalid value encountered:RuntimeWarning")
MAGNITUDE = 1e12
VALUES = st.floats(min_value=-MAGNITUDE, max_value=MAGNITUDE)
#: a margin: zero, or of any order of magnitude (so results land on both sides of the tube's edge)
def margin(low: int, high: int) -> st.SearchStrategy[float]:
    return st.just(0.0) | st.builds(lambda e, m: m * 10.0 ** e, st.integers(low, high), st.floats(1.0, 10.0))


MARGINS = st.fixed_dictionaries({"time_margin": margin(-4, 0), "rel_time_margin": margin(-5, -1),
                                 "value_margin": margin(-6, 0), "abs_margin": margin(-9, 6)})


@st.composite
def times(draw, n: int, start: float = 0.0, stop: float = 10.0) -> np.ndarray:
    """n non-decreasing times in [start, stop], some repeated (a vertical jump of the signal)."""
    # (no subnormal times: stamps 1e-313 s apart overflow np.interp's slopes; not a time base anyone uses)
    t = np.sort(np.array(draw(st.lists(st.floats(start, stop, allow_subnormal=False), min_size=n, max_size=n))))
    if n > 2 and draw(st.booleans()):
        i = draw(st.integers(1, n - 1))
        t[i] = t[i - 1]
    return t


@st.composite
def signal(draw, min_size: int = 1, max_size: int = 30, start: float = 0.0, stop: float = 10.0):
    n = draw(st.integers(min_size, max_size))
    return draw(times(n, start, stop)), np.array(draw(st.lists(VALUES, min_size=n, max_size=n)))


@st.composite
def case(draw):
    """A reference, and a result inside its time span (samples where the reference is defined)."""
    t_ref, y_ref = draw(signal(min_size=2))
    t_ref[0], t_ref[-1] = 0.0, 10.0
    t_res, y_res = draw(signal(min_size=1, start=0.0, stop=10.0))
    t_res[0], t_res[-1] = 0.0, 10.0   # covers the reference span (else it fails whatever the margins)
    if draw(st.booleans()):   # near the reference: the interesting cases are close to the tube's edge
        size = 10.0 ** draw(st.integers(-9, 9))
        y_res = np.interp(t_res, t_ref, y_ref) + size * np.array(
            draw(st.lists(st.floats(-1.5, 1.5), min_size=t_res.size, max_size=t_res.size)))
    return t_res, y_res, t_ref, y_ref


def wider(draw, margins: dict, names: tuple[str, ...]) -> dict:
    """The margins, those named made larger: by a factor or by an amount from tiny to large."""
    def widen(v: float) -> float:
        return draw(st.floats(1.0, 4.0)) * v if v > 0 and draw(st.booleans()) else v + draw(margin(-9, 3))
    return {k: widen(v) if k in names else v for k, v in margins.items()}


@PROPERTY
@given(case(), MARGINS, st.data())
def test_wider_value_margins_never_turn_a_pass_into_a_fail(c, margins, data):
    before = compare_signals(*c, **margins)
    after = compare_signals(*c, **wider(data.draw, margins, ("value_margin", "abs_margin")))
    assert after.value_margin >= before.value_margin
    assert after.passed or not before.passed, (before.describe(), after.describe())
    if np.isfinite(c[1]).all():   # (max_excess reports the worst finite excess once there is one)
        assert after.n_outside <= before.n_outside and after.max_excess <= before.max_excess


@PROPERTY
@given(case(), MARGINS, st.data())
def test_wider_time_margins_never_turn_a_pass_into_a_fail_for_a_result_within_the_reference_span(c, margins, data):
    before = compare_signals(*c, **margins)
    after = compare_signals(*c, **wider(data.draw, margins, ("time_margin", "rel_time_margin")))
    assert after.time_margin >= before.time_margin
    assert after.passed or not before.passed, (before.describe(), after.describe())
    if np.isfinite(c[1]).all():   # (max_excess reports the worst finite excess once there is one)
        assert after.n_outside <= before.n_outside and after.max_excess <= before.max_excess


def test_wider_time_margin_beyond_the_reference_span():
    t_ref, y_ref = [0.0, 1.0], [0.0, 0.0]
    t_res, y_res = [0.0, 0.5, 1.0, 1.5], [0.0, 0.0, 0.0, 100.0]
    assert compare_signals(t_res, y_res, t_ref, y_ref, time_margin=0.1, rel_time_margin=0.0).passed
    assert compare_signals(t_res, y_res, t_ref, y_ref, time_margin=0.6, rel_time_margin=0.0).passed


@PROPERTY
@given(signal(min_size=1), MARGINS | st.just(dict.fromkeys(("time_margin", "rel_time_margin", "value_margin",
                                                              "abs_margin"), 0.0)))
def test_the_reference_passes_against_itself_with_any_margins(ref, margins):
    t_ref, y_ref = ref
    result = compare_signals(t_ref, y_ref, t_ref, y_ref, **margins)
    assert result.passed, result.describe()
    assert result.n_outside == 0 and result.max_excess == 0.0 and result.tube_use == 0.0


@PROPERTY
@given(signal(min_size=1), MARGINS, st.data())
def test_a_result_within_the_value_margin_of_the_reference_passes(ref, margins, data):
    """On the reference's own samples, y_ref + u * w with |u| <= 1 lies in the tube (w = the value margin)."""
    t_ref, y_ref = ref
    w = TubeOptions(**margins).effective_value_margin(y_ref)
    u = np.array(data.draw(st.lists(st.floats(-1.0, 1.0), min_size=t_ref.size, max_size=t_ref.size)))
    result = compare_signals(t_ref, y_ref + u * w, t_ref, y_ref, **margins)
    assert result.value_margin == w
    assert result.passed, result.describe()
    # the margin used is w, up to the rounding of y_ref + u * w (an ulp of the larger of the two)
    assert (result.tube_use - 1.0) * w <= 2 * np.spacing(max(float(np.abs(y_ref).max()), w))
