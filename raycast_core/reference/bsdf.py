"""Whitted BSDF terms: Lambert, normalised Blinn–Phong, mirror reflection, Fresnel refraction.

In:  arrays of unit vectors (N,3) and cosines (N,), float64; colours (N,3) or (3,).
Out: the functions below, each (N,) or (N,3) float64, never NaN (clamped square roots).

* ``lambert(color, E, cos_s) = color/π · E · cos_s``
* ``blinn_phong(ks, e, n, wi, d, E, cos_s) = ks (e+8)/(8π) max(0, n·h)^e E cos_s``, h = norm(wi − d)
* ``reflect(d, n) = d − 2(d·n) n``
* ``fresnel_dielectric(cos_i, eta) -> (F, cos_t, tir)``: η = η_i/η_t, sin²θ_t = η²(1 − cos_i²);
  TIR where sin²θ_t >= 1 (F = 1, cos_t = 0); else rs = (η cos_i − cos_t)/(η cos_i + cos_t),
  rp = (cos_i − η cos_t)/(cos_i + η cos_t), F = (rs² + rp²)/2 (unpolarised, exact Fresnel).
* ``refract(d, n, eta, cos_i, cos_t) = normalize(η d + (η cos_i − cos_t) n)`` (Snell, n on the side
  of the incoming ray: d·n <= 0).
"""
from __future__ import annotations

import math

import numpy as np


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _unit(v):
    n = np.sqrt(_dot(v, v))[..., None]
    return np.where(n > 0, v / np.where(n > 0, n, 1), 0.0)


def lambert(color, E, cos_s):
    return np.asarray(color) / math.pi * E * np.asarray(cos_s)[..., None]


def blinn_phong(ks, exponent, n, wi, d, E, cos_s):
    h = _unit(wi - d)
    c = np.maximum(0.0, _dot(n, h))
    e = np.asarray(exponent, np.float64)
    lobe = (e + 8.0) / (8.0 * math.pi) * c ** e
    return np.asarray(ks) * (lobe * np.asarray(cos_s))[..., None] * E


def reflect(d, n):
    return d - 2.0 * _dot(d, n)[..., None] * n


def fresnel_dielectric(cos_i, eta):
    cos_i = np.clip(np.asarray(cos_i, np.float64), 0.0, 1.0)
    eta = np.asarray(eta, np.float64)
    sin2_t = eta * eta * (1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.clip(1.0 - sin2_t, 0.0, 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
        rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    F = 0.5 * (rs * rs + rp * rp)
    # Both denominators vanish only at cos_i = 0 (grazing) where F -> 1.
    F = np.where(tir | ~np.isfinite(F), 1.0, F)
    return F, np.where(tir, 0.0, cos_t), tir


def refract(d, n, eta, cos_i, cos_t):
    eta = np.asarray(eta, np.float64)[..., None]
    t = eta * d + (eta * np.asarray(cos_i)[..., None] - np.asarray(cos_t)[..., None]) * n
    return _unit(t)
