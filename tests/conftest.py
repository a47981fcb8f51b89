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


@pytest.fixture(scope="session")
def loop_equals_vector_env():
    """check(policy, act): the 90 paper trials of `policy` through the closed loop with an
    ideal reality, the paper's stop rule and no slow zone or latency, against `act` in the
    vector env: the same final poses and steps, every trial docked. Returns the vector
    env's trials."""

    def check(policy, act):
        from mowerlib.control import ControlConfig
        from mowerlib.evaluate import LoopSetup, run_protocol
        from mowerlib.reality import load_reality

        paper_loop = LoopSetup(reality=load_reality("ideal"), control=ControlConfig(
            stop_rule="paper", slow_zone_m=0.0, assumed_latency_steps=0))  # fmt: skip
        loop = run_protocol(policy, "paper90", runner="loop", setup=paper_loop)
        vector = run_protocol(act, "paper90", runner="vector")
        for a, b in zip(loop, vector, strict=True):
            assert (a.final_x_m, a.final_y_m, a.final_theta_deg) == pytest.approx(
                (b.final_x_m, b.final_y_m, b.final_theta_deg), abs=1e-9
            )
            assert a.steps == b.steps and a.end == b.end == "docked"
        return vector

    return check
