"""The kinematic world's trials stepped together (one detector batch per control period,
`mowerlib.control.loop.drive_together`) equal the one-at-a-time reference bit for bit."""

import dataclasses

import numpy as np
import pytest

from mowerlib.control import ControlLoop
from mowerlib.control.loop import drive_together
from mowerlib.evaluate import run
from mowerlib.evaluate.runners import RUNNERS
from mowerlib.evaluate.worlds import make_world
from mowerlib.evaluate.writers import write_results

AGENT, FIELD = "results/agent.pt", "results/detector-field.pt"


def _trials_csv(world, controller, out, protocol, n):
    ev = run(protocol, world, controller, n_trials=n)
    write_results(ev.trials, out)
    return ev, (out / "trials.csv").read_bytes()


@pytest.mark.parametrize(
    ("controller", "detector", "protocol", "n"),
    # the detector's frames cost most of the suite's time: 8 wide random starts (their
    # trials end at different periods, so the detector's batch shrinks as they finish), and
    # 30 random starts with perfect readings
    [(AGENT, FIELD, "random-wide", 8), (AGENT, None, "random", 30),
     ("p-controller", None, "random", 30)],
    ids=["agent-field-detector", "agent-perfect-readings", "p-controller-perfect-readings"],
)
def test_stepped_together_equals_one_at_a_time_row_for_row(tmp_path, controller, detector,
                                                            protocol, n):  # fmt: skip
    world = make_world("kinematic", detector=detector, reality="default")
    assert world.runner == "loop"  # what `run` uses by default: the trials stepped together
    serial = dataclasses.replace(world, runner="loop-serial")
    together, a = _trials_csv(world, controller, tmp_path / "together", protocol, n)
    one, b = _trials_csv(serial, controller, tmp_path / "serial", protocol, n)
    assert len(together.trials) == len(one.trials) == n
    assert a == b  # trials.csv byte for byte
    for x, y in zip(together.trials, one.trials, strict=True):
        assert x.row() == y.row()
    # not a vacuous comparison: the trials differ among themselves
    assert len({r.final_x_m for r in together.trials}) > 0.85 * n
    assert len({r.steps for r in together.trials}) > 1  # the batch shrank as trials ended


def test_detector_batch_equals_its_frames_one_at_a_time():
    from mowerlib.detect.infer import MarkerDetector
    from mowerlib.geometry import GeometryConfig
    from mowerlib.sim.sensors import RenderedCamera

    detector = MarkerDetector.load(FIELD)
    frames = np.stack([
        RenderedCamera("field", GeometryConfig(), seed=s, image_noise_sigma=2.0).capture(
            (0.1 * (s % 3 - 1), -1.6 + 0.07 * s, 0.04 * (s - 6)))
        for s in range(13)
    ])  # fmt: skip
    one = np.stack([detector(f) for f in frames])
    assert np.isfinite(one).sum() > 20
    conf, boxes = zip(*(detector.raw_best(f[None]) for f in frames), strict=True)
    for n in (1, 2, 7, 13):
        np.testing.assert_array_equal(detector.readings_batch(frames[:n]), one[:n])
        batch_conf, batch_boxes = detector.raw_best(frames[:n])  # the raw outputs too
        np.testing.assert_array_equal(batch_conf, np.concatenate(conf[:n]))
        np.testing.assert_array_equal(batch_boxes, np.concatenate(boxes[:n]))


def test_drive_together_refuses_unmatched_lists():
    from mowerlib.baselines import PController
    from mowerlib.core import DockingConfig

    loop = ControlLoop(PController(DockingConfig().action_array), DockingConfig().action_array)
    with pytest.raises(ValueError, match="1 loops, 0 plants, 1 sensors"):
        drive_together([loop], [], [object()])


def test_the_serial_reference_is_a_registered_runner():
    assert RUNNERS["loop-serial"].__name__ == "_run_loop_serial"
