"""Pair laws: Eq. 11-13 identities and derivatives, granular contact law (Eqs. 9-10)."""

import numpy as np
import pytest

from pldem import pair_laws as pl


@pytest.mark.parametrize("n", [2.0, 3.0, 6.0])
def test_lj_constants_match_eqs_12_13(n):
    K0, R = 1750.0, 2e-3
    assert pl.lj_force(R, R, K0, n) == pytest.approx(0.0, abs=1e-12)
    assert pl.lj_stiffness(R, R, K0, n) == pytest.approx(K0, rel=1e-12)  # Eq. 12
    s_d = pl.peak_ratio(n) * R
    assert pl.lj_stiffness(s_d, R, K0, n) == pytest.approx(0.0, abs=1e-9 * K0)  # Eq. 13
    s = np.linspace(0.8 * R, 3 * R, 200001)
    F = pl.lj_force(s, R, K0, n)
    assert s[np.argmax(F)] == pytest.approx(s_d, rel=1e-4)
    assert F.max() == pytest.approx(float(pl.lj_peak_force(R, K0, n)), rel=1e-9)
    # energy well depth D = K0 R^2 / (2 n^2)
    assert pl.lj_energy(R, R, K0, n) == pytest.approx(-K0 * R**2 / (2 * n * n), rel=1e-12)


def test_force_and_stiffness_are_derivatives():
    K0, R, n = 1000.0, 1e-3, 2.0
    s = np.linspace(0.5 * R, 2.0 * R, 50)
    h = 1e-6 * R
    dphi = (pl.lj_energy(s + h, R, K0, n) - pl.lj_energy(s - h, R, K0, n)) / (2 * h)
    np.testing.assert_allclose(pl.lj_force(s, R, K0, n), dphi, rtol=1e-6, atol=1e-9 * K0 * R)
    dF = (pl.lj_force(s + h, R, K0, n) - pl.lj_force(s - h, R, K0, n)) / (2 * h)
    np.testing.assert_allclose(pl.lj_stiffness(s, R, K0, n), dF, rtol=1e-6, atol=1e-7 * K0)
    # tangent used in Newton is the non-negative part (paper Fig. 3b)
    Kt = pl.lj_tangent_stiffness(s, R, K0, n)
    assert np.all(Kt >= 0)
    below = s < pl.peak_ratio(n) * R
    np.testing.assert_array_equal(Kt[below], pl.lj_stiffness(s, R, K0, n)[below])
    np.testing.assert_array_equal(Kt[~below], 0.0)


def test_contact_law_is_repulsive_smooth_and_calibrated():
    K0, sc, n = 500.0, 1e-3, 3.0
    c = pl.contact_coefficient(K0, sc, n)
    s = np.linspace(0.3 * sc, 1.5 * sc, 101)
    F = pl.contact_force(s, sc, c, n)
    assert np.all(F <= 0) and np.all(F[s >= sc] == 0)
    assert pl.contact_stiffness(sc * (1 - 1e-12), sc, c, n) == pytest.approx(K0, rel=1e-9)
    h = 1e-7 * sc
    inside = s < sc - 2 * h
    dphi = (pl.contact_energy(s + h, sc, c, n) - pl.contact_energy(s - h, sc, c, n)) / (2 * h)
    np.testing.assert_allclose(F[inside], dphi[inside], rtol=1e-6)
    dF = (pl.contact_force(s + h, sc, c, n) - pl.contact_force(s - h, sc, c, n)) / (2 * h)
    np.testing.assert_allclose(pl.contact_stiffness(s, sc, c, n)[inside], dF[inside], rtol=1e-6)
    # Eq. 10 shape: F + c s^-n is constant inside contact
    np.testing.assert_allclose((F + c * s ** (-n))[inside], c * sc ** (-n), rtol=1e-12)


def test_law_rejects_bad_parameters():
    with pytest.raises(ValueError, match="K0"):
        pl.LennardJonesLaw(K0=-1.0)
    with pytest.raises(ValueError, match="critical_strain"):
        pl.LennardJonesLaw(K0=1.0, critical_strain=0.5)


def test_force_and_energy_keep_precision_at_tiny_stretch():
    K0, R, n = 1750.0, 2e-3, 2.0
    for rel in (1e-6, 1e-9, 1e-12):
        ds = rel * R
        F = pl.lj_force(R + ds, R, K0, n, ds)
        E = pl.lj_energy_above_minimum(R + ds, R, K0, n, ds)
        # linear limit: F = K0 ds (1 - O(rel)), E = K0 ds^2 / 2
        assert F == pytest.approx(K0 * ds, rel=5 * rel + 1e-12)
        assert E == pytest.approx(0.5 * K0 * ds**2, rel=5 * rel + 1e-12)


@pytest.mark.parametrize("n", [2.0, 6.0])
def test_fused_response_equals_the_separate_laws(n):
    K0, R = 1000.0, 1e-3
    s = np.linspace(0.6 * R, 2.5 * R, 101)
    F, K, E = pl.lj_response(s, R, K0, n, s - R)
    np.testing.assert_allclose(F, pl.lj_force(s, R, K0, n, s - R), rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(K, pl.lj_stiffness(s, R, K0, n), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(
        E, pl.lj_energy_above_minimum(s, R, K0, n, s - R), rtol=1e-13, atol=1e-24
    )
