"""PSD constants, units and variances (known-solution checks)."""

import numpy as np
import pytest

from track.psd import (
    GermanHighSpeedPSD,
    PiecewisePowerLawPSD,
    RationalPSD,
    band_from_wavelengths,
    psd_for,
)

# Reference constants: docs/model.md, "Track and the wheel–rail interface".
WC, WR, WS, B = 0.8246, 0.0206, 0.4380, 0.75
AV = {"low": 4.032e-7, "high": 1.080e-6}
AA = {"low": 2.119e-7, "high": 6.125e-7}


def _closed_form_variance(a, lo, hi):
    # ∫ a wc²/((Ω²+wr²)(Ω²+wc²)) dΩ by partial fractions.
    def prim(w):
        return a * WC**2 / (WC**2 - WR**2) * (np.arctan(w / WR) / WR - np.arctan(w / WC) / WC)
    return prim(hi) - prim(lo)


@pytest.mark.parametrize("level", ["low", "high"])
def test_german_values_match_model_spec(level):
    om = np.array([0.05, 0.3, 1.0, 3.0])
    base = WC**2 / ((om**2 + WR**2) * (om**2 + WC**2))
    np.testing.assert_allclose(GermanHighSpeedPSD("vertical", level)(om), AV[level] * base, rtol=1e-13)
    np.testing.assert_allclose(GermanHighSpeedPSD("alignment", level)(om), AA[level] * base, rtol=1e-13)
    cross = AV[level] / B**2 * base * om**2 / (om**2 + WS**2)
    np.testing.assert_allclose(GermanHighSpeedPSD("cross_level", level)(om), cross, rtol=1e-13)


@pytest.mark.parametrize("field, a", [("vertical", AV["low"]), ("alignment", AA["low"])])
def test_german_variance_equals_closed_form(field, a):
    band = band_from_wavelengths(2.0, 80.0)
    expected = _closed_form_variance(a, *band)
    assert psd_for("german", field).variance(band) == pytest.approx(expected, rel=1e-8)


def test_default_level_is_low_and_callable_keeps_shape():
    s = psd_for("german", "vertical")
    assert s.level == "low"
    assert s(np.ones((2, 5))).shape == (2, 5)


def test_piecewise_power_law_converts_units_and_integrates():
    # Two pieces, A/fⁿ in mm²/(1/m); reference: S_Ω dΩ = S_f df with 1 mm² = 1e-6 m².
    s = PiecewisePowerLawPSD((0.1,), (2.0e-3, 1.0e-4), (2.0, 3.3))
    f = np.array([0.05, 0.2])
    sf = np.array([2.0e-3 / 0.05**2, 1.0e-4 / 0.2**3.3])
    np.testing.assert_allclose(s(2 * np.pi * f), sf * 1e-6 / (2 * np.pi), rtol=1e-13)
    f1, f2 = 0.02, 0.5
    exact = 1e-6 * (
        2.0e-3 * (0.1**-1 - f1**-1) / -1.0 + 1.0e-4 * (f2**-2.3 - 0.1**-2.3) / -2.3
    )
    assert s.variance((2 * np.pi * f1, 2 * np.pi * f2)) == pytest.approx(exact, rel=1e-8)
    angle = PiecewisePowerLawPSD((0.1,), (2.0e-3, 1.0e-4), (2.0, 3.3), angle_base_m=1.5)
    np.testing.assert_allclose(angle(2 * np.pi * f), s(2 * np.pi * f) / 1.5**2, rtol=1e-13)


def test_rational_with_zero_pole_is_inverse_square():
    s = RationalPSD(2.0, (0.0,))
    np.testing.assert_allclose(s(np.array([0.5, 2.0])), [8.0, 0.5])


def test_input_validation_names_the_argument():
    with pytest.raises(ValueError, match="omega"):
        psd_for("german", "vertical")(np.array([-1.0]))
    with pytest.raises(ValueError, match="FRA"):
        psd_for("fra", "vertical")
    with pytest.raises(ValueError, match="field"):
        GermanHighSpeedPSD("gauge")
    with pytest.raises(ValueError, match="lambda_max"):
        band_from_wavelengths(2.0, 1.0)
