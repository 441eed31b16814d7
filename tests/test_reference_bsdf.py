"""BSDF terms (raycast_core/reference/bsdf.py): Fresnel limits, TIR with no NaN near the critical
angle (hard case 10), Snell's law, reflection, Lambert and Blinn–Phong normalisation."""
import math

import numpy as np
import pytest

from raycast_core.reference.bsdf import blinn_phong, fresnel_dielectric, lambert, reflect, refract


def test_fresnel_normal_incidence_and_grazing():
    for eta in (1 / 1.5, 1.5 / 1.0, 1 / 1.33):
        F, cos_t, tir = fresnel_dielectric(np.array([1.0]), np.array([eta]))
        # Normal incidence: F = ((n1 − n2)/(n1 + n2))² (eta = n1/n2), e.g. 0.04 for glass.
        assert F[0] == pytest.approx(((eta - 1) / (eta + 1)) ** 2, rel=1e-12)
        assert cos_t[0] == 1.0 and not tir[0]
    assert fresnel_dielectric(np.array([1.0]), np.array([1 / 1.5]))[0][0] == pytest.approx(0.04)
    F, _, _ = fresnel_dielectric(np.array([0.0, 1e-9]), np.array([1 / 1.5, 1 / 1.5]))
    assert F[0] == 1.0                        # 90°: everything reflects
    assert F[1] == pytest.approx(1.0, abs=1e-8)


def test_fresnel_matches_textbook_at_45_degrees():
    # Air→glass at 45°: sinθt = sin45/1.5; Rs, Rp from the Fresnel equations in angle form.
    ti = math.radians(45)
    tt = math.asin(math.sin(ti) / 1.5)
    rs = (math.sin(ti - tt) / math.sin(ti + tt)) ** 2
    rp = (math.tan(ti - tt) / math.tan(ti + tt)) ** 2
    F, cos_t, _ = fresnel_dielectric(np.array([math.cos(ti)]), np.array([1 / 1.5]))
    assert F[0] == pytest.approx((rs + rp) / 2, rel=1e-12)
    assert cos_t[0] == pytest.approx(math.cos(tt), rel=1e-14)


def test_case10_tir_past_critical_angle_no_nan():
    eta = 1.5                                 # inside glass, going out
    crit = math.asin(1 / eta)
    ang = crit + np.array([-1e-6, -1e-9, 0.0, 1e-9, 1e-6, 0.3])
    cos_i = np.cos(ang)
    F, cos_t, tir = fresnel_dielectric(cos_i, np.full(ang.size, eta))
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(cos_t))
    assert not tir[0] and tir[-2] and tir[-1]
    assert np.all(F[tir] == 1.0)
    # Just below the critical angle F approaches 1 continuously (d F/dθ is infinite there).
    assert 0.95 < F[0] < 1.0
    d = np.stack([np.sin(ang), 0 * ang, -cos_i], 1)       # incoming, normal +z on the incoming side
    n = np.tile([0, 0, 1.0], (ang.size, 1))
    t = refract(d, n, np.full(ang.size, eta), cos_i, cos_t)
    assert np.all(np.isfinite(t))
    assert np.all(np.abs(np.linalg.norm(t[~tir], axis=1) - 1) < 1e-12)
    # At −1e-6 rad the refracted ray is grazing: sinθt = η sinθi just below 1.
    assert t[0, 0] == pytest.approx(eta * math.sin(ang[0]), rel=1e-12)


def test_refract_obeys_snell_and_reflect_mirrors():
    rng = np.random.default_rng(0)
    n = np.tile([0, 0, 1.0], (200, 1))
    ti = rng.uniform(0, 1.5, 200)
    phi = rng.uniform(0, 2 * np.pi, 200)
    d = np.stack([np.sin(ti) * np.cos(phi), np.sin(ti) * np.sin(phi), -np.cos(ti)], 1)
    eta = 1 / 1.5
    F, cos_t, tir = fresnel_dielectric(np.cos(ti), np.full(200, eta))
    t = refract(d, n, np.full(200, eta), np.cos(ti), cos_t)
    sin_t = np.linalg.norm(t[:, :2], axis=1)
    np.testing.assert_allclose(sin_t, eta * np.sin(ti), atol=1e-12)       # Snell: n1 sin = n2 sin
    assert np.all(t[:, 2] < 0)                                            # continues downwards
    np.testing.assert_allclose(np.cross(d, n)[:, :2] / np.sin(ti)[:, None],
                               np.cross(t, n)[:, :2] / sin_t[:, None], atol=1e-9)  # same plane
    r = reflect(d, n)
    np.testing.assert_allclose(r, d * [1, 1, -1], atol=1e-15)


def test_lambert_and_phong_energy_normalisation():
    # Lambert: color/π · E · cos.
    np.testing.assert_allclose(lambert(np.array([[0.5, 1, 0]]), np.array([[2.0, 2, 2]]), [0.5]),
                               [[0.5 / math.pi, 1 / math.pi, 0]], rtol=1e-15)
    # Normalised Blinn–Phong at the specular peak (h = n): ks (e+8)/(8π) E cos.
    n = np.array([[0, 0, 1.0]])
    wi = np.array([[0.6, 0, 0.8]])
    d = np.array([[0.6, 0, -0.8]])            # mirror of wi: h = normalize(wi − d) = n
    val = blinn_phong(np.array([[1.0, 1, 1]]), np.array([20.0]), n, wi, d, np.array([[1.0, 1, 1]]),
                      np.array([0.8]))
    np.testing.assert_allclose(val, (28 / (8 * math.pi)) * 0.8, rtol=1e-14)
    # Away from the peak the lobe falls as (n·h)^e.
    d2 = np.array([[0.0, 0, -1.0]])
    h = (wi - d2) / np.linalg.norm(wi - d2)
    val2 = blinn_phong(np.array([[1.0, 1, 1]]), np.array([20.0]), n, wi, d2,
                       np.array([[1.0, 1, 1]]), np.array([0.8]))
    np.testing.assert_allclose(val2, (28 / (8 * math.pi)) * h[0, 2] ** 20 * 0.8, rtol=1e-13)
