"""The field style's colours: distractors on the ground and mower bodies, drawn by weight."""

from __future__ import annotations

import numpy as np

__all__ = ["DISTRACTOR_COLOURS", "BODY_COLOURS", "random_colour"]

# colour name → (weight in draws, RGB low, RGB high)
DISTRACTOR_COLOURS = {
    "red": (2, [150, 0, 0], [255, 60, 60]),
    "dark": (2, [0, 0, 0], [50, 50, 50]),
    "yellow": (1, [200, 170, 0], [255, 230, 80]),
    "white": (1, [200, 200, 200], [255, 255, 255]),
}
BODY_COLOURS = {
    "green": (2, [20, 90, 20], [70, 160, 60]),
    "yellow": (1, [200, 170, 20], [250, 210, 70]),
    "grey": (1, [90, 90, 90], [170, 170, 170]),
    "white": (1, [200, 200, 200], [245, 245, 245]),
    "red": (1, [120, 30, 20], [170, 60, 40]),  # dull red: a hard distractor
}


def random_colour(rng: np.random.Generator, colours: dict) -> tuple[str, np.ndarray]:
    """A colour name drawn by weight, and its RGB drawn in its range. Every range is drawn,
    in table order, whatever the name: the generator's stream does not depend on it."""
    names = [name for name, (weight, _, _) in colours.items() for _ in range(weight)]
    kind = rng.choice(names)
    drawn = {name: rng.uniform(low, high) for name, (_, low, high) in colours.items()}
    return str(kind), drawn[kind]
