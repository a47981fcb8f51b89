import math

import numpy as np
import pytest

from mowerlib.core.kinematics import step_unicycle, step_unicycle_one


def fine_integration(x, y, th, v, w, dt, n=4000):
    """RK4 of Ẋ = −v sin θ, Ẏ = v cos θ, θ̇ = ω in n substeps."""
    h = dt / n

    def f(s):
        return np.array([-v * math.sin(s[2]), v * math.cos(s[2]), w])

    s = np.array([x, y, th], dtype=float)
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize("omega", [-0.6, -0.1, 0.0, 1e-12, 0.3, 0.6, 2.0])
@pytest.mark.parametrize("theta", [-0.5, 0.0, 0.4])
def test_exact_arc_matches_fine_integration(theta, omega):
    x0, y0, v, dt = 0.1, -0.1, 0.2, 0.2
    expected = fine_integration(x0, y0, theta, v, omega, dt)
    one = step_unicycle_one(x0, y0, theta, v, omega, dt)
    batch = step_unicycle(np.array([x0]), np.array([y0]), np.array([theta]),
                          np.array([v]), np.array([omega]), dt)  # fmt: skip
    np.testing.assert_allclose(one, expected, atol=1e-6)
    np.testing.assert_allclose(np.array(batch)[:, 0], expected, atol=1e-6)
    np.testing.assert_allclose(one, np.array(batch)[:, 0], atol=1e-15)


def test_heading_convention_positive_theta_turns_toward_minus_x():
    x, y, th = step_unicycle_one(0.0, 0.0, math.radians(30), 0.1, 0.0, 1.0)
    assert x == pytest.approx(-0.05) and y == pytest.approx(0.1 * math.cos(math.radians(30)))
    assert th == pytest.approx(math.radians(30))
