"""The field renderer reuses a scene's background (ground, shadow, distractors: what does
not see the pose) when called again with its generator in the same state — a trial's camera
re-seeds it every frame — and the frames are those drawn from scratch, bit for bit."""

import dataclasses

import numpy as np

from mowerlib.geometry import GeometryConfig
from mowerlib.sim.daylight import LIGHTS
from mowerlib.sim.field import FieldRenderer, FieldStyleConfig

STYLE = FieldStyleConfig(n_textures=1, camera_jitter_m=0.0, camera_jitter_deg=0.0,
                         occlusion_probability=0.0, daylight=LIGHTS["daytime"])  # fmt: skip
POSES = [(0.05, -1.4, 0.1), (0.0, -0.9, -0.05), (-0.1, -0.5, 0.2)]


def _frame(renderer, pose, seed):
    rng = np.random.default_rng([seed, 0])
    frame = renderer.render(pose, rng)
    return frame, rng.random()  # the generator's state after the frame, as a draw


def test_a_reused_scene_gives_the_frames_drawn_from_scratch():
    for seed in (3, 11):
        reused = FieldRenderer(GeometryConfig(), STYLE, seed=seed)
        for pose in POSES:
            a, after_a = _frame(reused, pose, seed)
            b, after_b = _frame(FieldRenderer(GeometryConfig(), STYLE, seed=seed), pose, seed)
            np.testing.assert_array_equal(a.image, b.image)
            np.testing.assert_array_equal(a.boxes_px, b.boxes_px)
            assert after_a == after_b
        assert reused._scene is not None  # the background was kept


def test_another_generator_state_or_style_draws_a_new_scene():
    renderer = FieldRenderer(GeometryConfig(), STYLE, seed=3)
    first, _ = _frame(renderer, POSES[0], 3)
    other, _ = _frame(renderer, POSES[0], 4)  # another scene at the same pose
    assert not np.array_equal(first.image, other.image)
    renderer.style = dataclasses.replace(STYLE, n_distractors=(0, 0))
    plain, _ = _frame(renderer, POSES[0], 3)
    fresh = FieldRenderer(GeometryConfig(), renderer.style, seed=3)
    np.testing.assert_array_equal(plain.image, _frame(fresh, POSES[0], 3)[0].image)


def test_a_reused_scene_develops_only_what_the_mower_changed_and_gives_the_whole_frame(
    monkeypatch,
):
    """The partial path (only the mower's part of the frame lit, blurred, noised and
    compressed again) against every frame developed whole: the same bytes, over scenes with
    both blurs (one wide), dusk, an occluder, and a mower near, far, at the frame's edges and
    out of it."""
    import mowerlib.sim.field as field

    blurs = []
    draw = field.draw_optics

    def spy(*args, **kwargs):
        optics = draw(*args, **kwargs)
        blurs.append("motion" if optics.kernel is not None else "gauss")
        return optics

    monkeypatch.setattr(field, "draw_optics", spy)
    rng = np.random.default_rng(5)
    poses = [(0.0, -0.45, 0.0), (0.0, -3.8, 0.3), (0.75, -1.0, 1.2), (-0.8, -0.7, -2.5),
             (3.0, -1.0, 0.0), (0.1, -1.5, 3.1)]  # fmt: skip
    poses += [(rng.uniform(-1.2, 1.2), rng.uniform(-3.5, -0.4), rng.uniform(-3, 3))
              for _ in range(3)]  # fmt: skip
    dusk = dataclasses.replace(STYLE, daylight=LIGHTS["dusk"], motion_blur_probability=0.6,
                               occlusion_probability=0.5)  # fmt: skip
    styles = [STYLE, dusk, dataclasses.replace(STYLE, blur_sigma_px=(1.5, 2.5))]  # a wide blur
    frames = 0
    for style in styles:
        for seed in range(4):
            fast = FieldRenderer(GeometryConfig(), style, seed=seed)
            whole = FieldRenderer(GeometryConfig(), style, seed=seed)
            whole.partial_updates = False
            for pose in poses:
                a, after_a = _frame(fast, pose, seed)
                b, after_b = _frame(whole, pose, seed)
                np.testing.assert_array_equal(a.image, b.image, err_msg=f"{seed} {pose}")
                np.testing.assert_array_equal(a.present, b.present)
                assert after_a == after_b
                frames += 1
    assert frames == 108 and {"motion", "gauss"} <= set(blurs)


def test_grow_snaps_and_clips_a_box():
    from mowerlib.sim.optics import grow

    assert grow((20, 40, 50, 70), 4, (180, 320)) == (16, 44, 46, 74)
    assert grow((20, 40, 50, 70), 0, (180, 320), snap=16) == (16, 48, 48, 80)
    assert grow((170, 180, 300, 320), 16, (180, 320), snap=16) == (144, 180, 272, 320)
    assert grow((0, 5, 0, 5), 8, (180, 320)) == (0, 13, 0, 13)


def test_the_sensor_noise_in_place_is_the_expression_it_replaces():
    from mowerlib.reality import add_image_noise

    rng = np.random.default_rng(5)
    for sigma in (0.5, 2.0, 40.0):  # 40: many pixels clipped at both ends
        image = rng.integers(0, 256, (180, 320, 3), dtype=np.uint8)
        image[:20] = 0
        image[-20:] = 255
        a, b = np.random.default_rng([7, 1]), np.random.default_rng([7, 1])
        expected = np.clip(image + a.normal(0, sigma, image.shape), 0, 255).astype(np.uint8)
        got = add_image_noise(image, sigma, b)
        assert got.dtype == np.uint8 and got.shape == image.shape
        np.testing.assert_array_equal(got, expected)
        assert a.random() == b.random()  # the generator drew the same numbers
    assert image.max() == 255 and image[:20].max() == 0  # the input is not written to
