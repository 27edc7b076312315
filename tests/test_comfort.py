"""ISO 2631-1 weightings and comfort measures against the numbers of docs/assumptions.md §2.2 and §10."""

import math

import numpy as np
import pytest
import scipy.signal as sg

from scenarios import comfort

REF_100_RAD_S = {"Wk": 0.7718, "Wd": 0.1261, "We": 0.06287, "Wc": 0.5145, "Wj": 1.019, "Wb": 0.8126}

# docs/assumptions.md §2.2 one-third-octave table at nominal centres: f, Wk, Wd, We (x 1000).
THIRD_OCTAVE = [
    (0.1, 31.2, 62.4, 62.5), (0.125, 48.6, 97.3, 97.5), (0.16, 79.0, 158.2, 158.9),
    (0.2, 121.2, 243.1, 244.6), (0.25, 181.7, 365.2, 368.4), (0.315, 262.9, 530.0, 536.3),
    (0.4, 352.1, 713.2, 723.3), (0.5, 418.2, 852.8, 862.4), (0.63, 458.7, 943.9, 938.7),
    (0.8, 477.0, 992.3, 941.3), (1.0, 482.5, 1011.0, 879.8), (1.25, 484.5, 1007.6, 772.2),
    (1.6, 494.2, 968.4, 631.8), (2.0, 531.4, 890.2, 511.5), (2.5, 630.5, 775.9, 409.0),
    (3.15, 804.0, 642.0, 323.1), (4.0, 967.2, 511.9, 253.1), (5.0, 1038.8, 409.1, 201.7),
    (6.3, 1054.4, 323.1, 159.6), (8.0, 1036.4, 253.1, 125.4), (10.0, 988.4, 201.7, 100.2),
    (12.5, 902.3, 160.9, 80.1), (16.0, 768.7, 125.4, 62.5), (20.0, 635.9, 100.2, 50.0),
    (25.0, 512.7, 80.0, 39.9), (31.5, 404.8, 63.2, 31.6), (40.0, 314.4, 49.4, 24.7),
    (50.0, 245.8, 38.8, 19.4), (63.0, 186.1, 29.5, 14.8), (80.0, 132.4, 21.1, 10.5),
    (100.0, 88.7, 14.1, 7.1),
]


@pytest.mark.parametrize("name,expected", REF_100_RAD_S.items())
def test_magnitude_at_100_rad_s(name, expected):
    got = comfort.weighting_magnitude(name, 100.0 / (2 * math.pi))
    assert got == pytest.approx(expected, rel=1e-3)


def test_wf_at_2_5_rad_s():
    assert comfort.weighting_magnitude("Wf", 2.5 / (2 * math.pi)) == pytest.approx(0.3888, rel=1e-3)


@pytest.mark.parametrize("column,name", [(1, "Wk"), (2, "Wd"), (3, "We")])
def test_third_octave_table(column, name):
    table = np.array(THIRD_OCTAVE)
    got = comfort.weighting_magnitude(name, table[:, 0]) * 1000.0
    # 0.5 % relative, but never tighter than half a unit of the last printed digit (0.05 of x1000)
    tol = np.maximum(0.005 * table[:, column], 0.05)
    assert np.all(np.abs(got - table[:, column]) <= tol), np.c_[table[:, 0], got, table[:, column]]


def test_wk_one_hertz_catches_step_normalisation_bug():
    assert comfort.weighting_magnitude("Wk", 1.0) == pytest.approx(0.482, abs=1e-3)


@pytest.mark.parametrize(
    "name,peak,f_peak", [("Wk", 1.0545, 6.17), ("Wd", 1.0126, 1.09), ("We", 0.949, 0.72)]
)
def test_extrema(name, peak, f_peak):
    f = np.geomspace(0.1, 100, 200001)
    mag = comfort.weighting_magnitude(name, f)
    i = int(np.argmax(mag))
    assert mag[i] == pytest.approx(peak, rel=1e-3)
    assert f[i] == pytest.approx(f_peak, rel=0.02)


@pytest.mark.parametrize("name", ["Wk", "Wd", "We", "Wc", "Wj", "Wb"])
def test_iir_matches_analog_at_1khz(name):
    fs = 1000.0
    f = np.geomspace(0.5, 63.0, 400)
    _, h = sg.sosfreqz(comfort.weighting_sos(name, fs), worN=f, fs=fs)
    err_db = 20 * np.log10(np.abs(h) / comfort.weighting_magnitude(name, f))
    assert np.max(np.abs(err_db)) < 0.1


def test_iir_wf_in_its_band():
    # Wf is a motion-sickness weighting (0.1-0.5 Hz); check it there, at a plausible rate.
    fs = 100.0
    f = np.geomspace(0.05, 1.0, 200)
    _, h = sg.sosfreqz(comfort.weighting_sos("Wf", fs), worN=f, fs=fs)
    err_db = 20 * np.log10(np.abs(h) / comfort.weighting_magnitude("Wf", f))
    assert np.max(np.abs(err_db)) < 0.02


def test_unknown_weighting_and_low_rate_fail_clearly():
    with pytest.raises(ValueError, match="unknown weighting"):
        comfort.weighting_magnitude("Wz", 1.0)
    with pytest.raises(ValueError, match="Nyquist"):
        comfort.weighting_sos("Wk", 150.0)


def _sine(f, fs=1000.0, seconds=20.0, rms_value=1.0):
    t = np.arange(int(seconds * fs)) / fs
    return rms_value * math.sqrt(2) * np.sin(2 * math.pi * f * t)


@pytest.mark.parametrize("method", ["iir", "fft"])
def test_rci_of_pure_sines(method):
    fs = 1000.0
    assert comfort.rci(None, None, _sine(6.3), fs, method=method) == pytest.approx(1.054, abs=1.5e-3)
    assert comfort.rci(_sine(1.0), None, None, fs, method=method) == pytest.approx(1.011, abs=1.5e-3)
    # y uses Wd as well; the three channels add in mean square
    both = comfort.rci(_sine(1.0), _sine(1.0), _sine(6.3), fs, method=method)
    assert both == pytest.approx(math.sqrt(2 * 1.0110**2 + 1.0544**2), rel=2e-3)


def test_rci_window_and_validation():
    fs = 1000.0
    z = _sine(6.3)
    assert comfort.rci(None, None, z, fs, window=(10.0, 19.0)) == pytest.approx(1.0544, rel=2e-3)
    with pytest.raises(ValueError):
        comfort.rci(None, None, None, fs)
    with pytest.raises(ValueError):
        comfort.rci(z, None, z[:-5], fs)
    with pytest.raises(ValueError):
        comfort.rci(None, None, z, fs, window=(30.0, 40.0))


def test_iir_and_fft_rms_agree_on_noise():
    fs = 1000.0
    x = np.random.default_rng(1).standard_normal(60_000)
    a = comfort.rms(comfort.apply_weighting("Wk", x, fs)[5000:])
    b = comfort.rms(comfort.apply_weighting("Wk", x, fs, method="fft")[5000:])
    assert a == pytest.approx(b, rel=5e-3)


def test_vdv_of_sine_and_constant():
    fs = 1000.0
    seconds = 8.0
    a = 2.0
    t = np.arange(int(seconds * fs)) / fs
    sine = a * np.sin(2 * math.pi * 4.0 * t)
    # integral of a^4 sin^4 over whole periods = a^4 T 3/8
    assert comfort.vdv(sine, fs) == pytest.approx(a * (3 * seconds / 8) ** 0.25, rel=1e-6)
    assert comfort.vdv(np.full(4000, 3.0), fs) == pytest.approx(3.0 * 4.0**0.25, rel=1e-12)


def test_mtvv_of_burst_and_sine():
    fs = 1000.0
    x = np.zeros(10_000)
    x[4000:5000] = 2.0  # one second at 2 m/s^2: the 1 s running r.m.s. peaks at exactly 2
    assert comfort.mtvv(x, fs) == pytest.approx(2.0, rel=1e-12)
    x[4000:4500] = 0.0  # half a second: peak running r.m.s. is sqrt(0.5 * 4)
    assert comfort.mtvv(x, fs) == pytest.approx(math.sqrt(2.0), rel=1e-12)
    sine = _sine(5.0, seconds=10.0, rms_value=0.7)
    assert comfort.mtvv(sine, fs) == pytest.approx(0.7, rel=1e-3)
    # exponential running r.m.s. of a long constant converges to the constant
    assert comfort.running_rms(np.full(20_000, 1.5), fs, kind="exponential")[-1] == pytest.approx(1.5, rel=1e-6)


def test_crest_factor_and_total_value():
    assert comfort.crest_factor(_sine(3.0)) == pytest.approx(math.sqrt(2), rel=1e-4)
    assert comfort.vibration_total_value(0.3, 0.4, 1.2) == pytest.approx(1.3)
    kx, ky, kz = comfort.K_FACTORS["seated_health"]
    assert comfort.vibration_total_value(1.0, 0.0, 1.0, (kx, ky, kz)) == pytest.approx(math.sqrt(1.96 + 1.0))


def test_welch_psd_of_white_noise_and_sine_power():
    fs = 200.0
    rng = np.random.default_rng(2)
    x = rng.standard_normal(200_000)
    f, p = comfort.welch_psd(x, fs, segment_seconds=10.0)
    assert f[1] - f[0] == pytest.approx(0.1)
    # unit-variance white noise, one-sided density 2/fs
    assert np.mean(p[10:-10]) == pytest.approx(2.0 / fs, rel=0.02)
    f, p = comfort.welch_psd(_sine(5.0, fs=fs, seconds=100.0, rms_value=0.5), fs, segment_seconds=10.0)
    assert np.trapezoid(p, f) == pytest.approx(0.25, rel=0.01)


def test_band_rms_and_spectral_weighted_rms():
    fs = 500.0
    rng = np.random.default_rng(4)
    x = rng.standard_normal(300_000)
    f, p = comfort.welch_psd(x, fs, segment_seconds=8.0)
    # white noise of unit variance: r.m.s. in a band is sqrt(bandwidth * 2 / fs)
    assert comfort.band_rms(f, p, 10.0, 60.0) == pytest.approx(math.sqrt(50.0 * 2 / fs), rel=0.02)
    time_domain = comfort.rms(comfort.apply_weighting("Wk", x, fs)[5000:])
    assert comfort.weighted_rms_from_psd("Wk", f, p) == pytest.approx(time_domain, rel=0.01)
    with pytest.raises(ValueError):
        comfort.band_rms(f, p, 3.0, 1.0)


def test_streaming_weighting_filter_matches_batch():
    fs = 1000.0
    x = np.random.default_rng(5).standard_normal(10_007)
    whole = comfort.apply_weighting("Wd", x, fs)
    filt = comfort.WeightingFilter("Wd", fs)
    pieces = np.concatenate([filt(c) for c in np.array_split(x, [1, 500, 4096, 9000])])
    np.testing.assert_allclose(pieces, whole, rtol=0, atol=1e-13)
    filt.reset()
    np.testing.assert_allclose(filt(x[:100]), whole[:100], atol=1e-13)


# --- the compiled weighting and the full-window MTVV give the same floats as the plain forms ------------

from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 3000), names=st.lists(st.sampled_from(["Wk", "Wd", "We", "Wc", "Wf"]), min_size=1, max_size=6),
       fs=st.sampled_from([500.0, 999.9, 1000.0, 2048.0]), seed=st.integers(0, 2**32 - 1),
       scale=st.floats(1e-6, 1e3))
def test_compiled_weighting_is_scipys_sosfilt_bit_for_bit(n, names, fs, seed, scale):
    """weighting.c filters several channels in one pass; each must be exactly what scipy.signal.sosfilt
    gives for it alone (the metrics, tables and references were made with sosfilt)."""
    assert comfort._weighting_library() is not None, "the compiled weighting should build on this machine"
    rng = np.random.default_rng(seed)
    signals = [(name, rng.standard_normal(n) * scale) for name in names]
    compiled = comfort.apply_weightings(signals, fs)
    for (name, x), y in zip(signals, compiled, strict=True):
        assert np.array_equal(y, sg.sosfilt(comfort.weighting_sos(name, fs), x))


@pytest.mark.parametrize("n", [1, 2, 7, 5001])
def test_two_signals_of_one_weighting_filtered_together_are_each_sosfilts(n):
    """Neighbouring signals with the same weighting share the vector lanes of one pass (weighting.c); each
    lane must still be exactly sosfilt's, also next to a lane that turns NaN."""
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n)
    x_nan = x[::-1].copy()
    x_nan[n // 2] = np.nan
    signals = [("Wd", x), ("Wd", x_nan), ("We", x * 3), ("We", x), ("Wk", x), ("Wk", -x), ("Wf", x)]
    compiled = comfort.apply_weightings(signals, 1000.0)
    for (name, xs), y in zip(signals, compiled, strict=True):
        assert np.array_equal(y, sg.sosfilt(comfort.weighting_sos(name, 1000.0), xs), equal_nan=True)


def test_compiled_weighting_keeps_non_finite_values_as_sosfilt_does():
    x = np.r_[np.zeros(10), np.nan, np.ones(10)]
    y = comfort.apply_weightings([("Wk", x)], 1000.0)[0]
    assert np.array_equal(y, sg.sosfilt(comfort.weighting_sos("Wk", 1000.0), x), equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 4000), fs=st.sampled_from([100.0, 999.9, 1000.0]), seed=st.integers(0, 2**32 - 1))
def test_mtvv_full_window_shortcut_equals_the_running_rms_peak(n, fs, seed):
    x = np.random.default_rng(seed).standard_normal(n) * 3.0
    r = comfort.running_rms(x, fs)
    m = max(1, int(round(fs)))
    assert comfort.mtvv(x, fs) == float(np.max(r[m - 1:] if r.size >= m else r))
