import math

import numpy as np
import pytest

import mowerlib.sim  # noqa: F401  (registers the env)
from mowerlib.geometry import Geometry

START_GRID = [
    (x, y, th)
    for x in (-0.2, 0.0, 0.2)
    for y in (-0.2, 0.0, 0.2)
    for th in (-30.0, -15.0, 0.0, 15.0, 30.0)
]  # (m, m, deg): the paper's 45 start poses


@pytest.fixture(scope="session")
def geometry() -> Geometry:
    return Geometry()


@pytest.fixture(scope="session")
def start_grid_rad() -> np.ndarray:
    return np.array([(x, y, math.radians(th)) for x, y, th in START_GRID])


@pytest.fixture(scope="session")
def near_final_rad() -> np.ndarray:
    """Near-final poses: Y = 1 m, |X| ≤ 5 cm, |θ| ≤ 10°."""
    xs = np.linspace(-0.05, 0.05, 11)
    ths = np.radians(np.linspace(-10, 10, 11))
    return np.array([(x, 1.0, th) for x in xs for th in ths])
