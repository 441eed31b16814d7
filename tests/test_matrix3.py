"""raycast_core.matrix3: BLAS-free row products against NumPy's ``@`` and their fixed sum order.

Expected values come from NumPy (``@`` and an explicit left-to-right sum written here)."""
import numpy as np

from raycast_core.matrix3 import rows_dot, rows_times


def test_rows_dot_and_rows_times_match_matmul():
    rng = np.random.default_rng(3)
    r = rng.normal(size=(2000, 3)) * 100
    v, m = rng.normal(size=3), rng.normal(size=(3, 3))
    # Tolerance: `@` may fuse multiply-adds or sum in another order, so the two differ by a few
    # roundings of terms of size |r| |m| (<= ~1e3 here): 1e-12 relative to that scale.
    scale = np.abs(r).max() * np.abs(m).max()
    np.testing.assert_allclose(rows_dot(r, v), r @ v, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(rows_times(r, m), r @ m, rtol=0, atol=1e-12 * scale)
    # Leading dimensions are kept.
    assert rows_times(r.reshape(40, 50, 3), m).shape == (40, 50, 3)
    assert rows_dot(r.reshape(40, 50, 3), v).shape == (40, 50)


def test_fixed_sum_order_and_float64_promotion():
    rng = np.random.default_rng(4)
    r32 = rng.normal(size=(500, 3)).astype(np.float32)
    m = rng.normal(size=(3, 3))
    r = r32.astype(np.float64)
    # Exactly (r0 m0j + r1 m1j) + r2 m2j in float64, whatever the input dtype.
    expect = np.stack([(r[:, 0] * m[0, j] + r[:, 1] * m[1, j]) + r[:, 2] * m[2, j] for j in range(3)], 1)
    out = rows_times(r32, m)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, expect)
    np.testing.assert_array_equal(rows_dot(r32, m[:, 1]), expect[:, 1])
