"""The labelling round trip: detector proposals → Label Studio / CVAT → a person's corrections
(this test edits the exports as the tools would write them) → import → a tiny training."""

import json
import zipfile

import numpy as np
import pytest

from mowerlib.detect.dataset import make_field_photos
from mowerlib.detect.exports import import_export
from mowerlib.detect.infer import MarkerDetector
from mowerlib.detect.labels import LabelError, load_split, read_labels_by_name
from mowerlib.detect.prelabel import prelabel_folder, propose_photos, score_proposals
from mowerlib.detect.train import DetectorTrainConfig, train_detector
from mowerlib.results import PROJECT_ROOT
from mowerlib.sim.daylight import DAYTIME
from mowerlib.sim.field import FieldStyleConfig

WEIGHTS = PROJECT_ROOT / "results" / "detector-field.pt"
W, H = 1280, 720


@pytest.fixture(scope="module")
def reviewed(tmp_path_factory):
    root = tmp_path_factory.mktemp("photos")
    # photos of a yard in daylight (the round trip is about boxes, not the light of dusk)
    style = FieldStyleConfig(n_textures=2, daylight=DAYTIME)
    photos = make_field_photos(6, root / "photos", seed=11, style=style)
    summary = prelabel_folder(root / "photos", root / "review", WEIGHTS)
    return root, photos, summary


def _assert_imported_exactly(out, expected):
    """Every photo imported, each with exactly the expected boxes {class: (4,) normalized}."""
    imported = read_labels_by_name(out)
    assert set(imported) == set(expected)
    for name, by_class in expected.items():
        boxes, present = imported[name]
        assert present.tolist() == [k in by_class for k in range(2)], name
        for k, box in by_class.items():
            np.testing.assert_allclose(boxes[k], box, atol=1e-6)


def _xyxy(cx, cy, w, h):
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def test_proposals_carry_confidences_and_are_good_enough_to_review(reviewed):
    root, photos, summary = reviewed
    proposals = summary["proposals"]
    assert summary["source"].startswith("detector") and proposals.scores is not None
    assert np.all(proposals.scores[proposals.found] >= 0.5)  # the detector's threshold
    figures = score_proposals(proposals.boxes_px / 4, proposals.found, photos.boxes_px / 4,
                              photos.present)  # fmt: skip
    assert figures["stop_button"]["within_2px_rate"] >= 0.8
    tasks = json.loads((root / "review" / "label_studio_tasks.json").read_text())
    assert (
        len(tasks) == 6
        and tasks[0]["data"]["image"] == "/data/local-files/?d=photos/photo_0000.jpg"
    )
    prediction = tasks[0]["predictions"][0]
    scores = [r["score"] for r in prediction["result"]]
    assert prediction["score"] == pytest.approx(min(scores)) and prediction["model_version"]
    first = prediction["result"][0]
    assert first["type"] == "rectanglelabels" and (first["from_name"], first["to_name"]) == (
        "label", "image"
    )  # fmt: skip
    assert (first["original_width"], first["original_height"]) == (W, H)
    k = 0 if first["value"]["rectanglelabels"] == ["stop_button"] else 1
    v = first["value"]
    np.testing.assert_allclose([v["x"] * W / 100, v["y"] * H / 100], proposals.boxes_px[0, k, :2],
                               atol=1e-9)  # fmt: skip
    config = (root / "review" / "label_studio_config.xml").read_text()
    assert '<RectangleLabels name="label" toName="image">' in config and "stop_button" in config
    sheet = root / "review" / "review_sheet.png"
    assert sheet.stat().st_size > 10_000


def test_cvat_round_trip_gives_exactly_the_corrected_boxes(reviewed, tmp_path):
    root, photos, summary = reviewed
    edit = tmp_path / "cvat"
    with zipfile.ZipFile(summary["cvat_yolo_zip"]) as zf:  # the person uploads it to CVAT ...
        zf.extractall(edit)
    assert (edit / "obj.names").read_text() == "stop_button\nlogo\n"
    assert (edit / "train.txt").read_text().splitlines()[0] == "obj_train_data/photo_0000.jpg"
    # ... moves photo 0's stop button, redraws its logo, deletes photo 1's logo, adds a box to
    # photo 2; CVAT's YOLO 1.1 export writes '%.6f'
    edited = {
        "photo_0000": {0: (0.512345, 0.601234, 0.031250, 0.041667),
                       1: (0.498765, 0.432109, 0.087500, 0.027778)},
        "photo_0001": {},
        "photo_0002": {0: (0.250000, 0.750000, 0.020000, 0.030000)},
    }  # fmt: skip
    for name, boxes in edited.items():
        lines = [f"{k} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}" for k, (cx, cy, w, h) in boxes.items()]
        (edit / "obj_train_data" / f"{name}.txt").write_text("".join(s + "\n" for s in lines))
    export = tmp_path / "task_export.zip"
    with zipfile.ZipFile(export, "w") as zf:
        for p in sorted(edit.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(edit).as_posix())
    report = import_export(export, tmp_path / "ours", split_fractions=(0.5, 0.5, 0.0))
    assert report["format"] == "cvat-yolo" and report["counts"] == {"train": 3, "val": 3}
    imported = read_labels_by_name(tmp_path / "ours")
    proposals = summary["proposals"]
    for i, path in enumerate(proposals.images):
        boxes, present = imported[path.stem]
        if path.stem in edited:
            expected = edited[path.stem]
            assert present.tolist() == [k in expected for k in range(2)]
            for k, box in expected.items():
                np.testing.assert_allclose(boxes[k], _xyxy(*box), atol=1e-6)
        else:  # accepted as proposed
            assert present.tolist() == proposals.found[i].tolist()
            for k in np.flatnonzero(present):
                np.testing.assert_allclose(boxes[k], proposals.boxes_px[i, k] / [W, H, W, H],
                                           atol=1e-6)  # fmt: skip

    # trained on: a tiny training on the corrected photos gives a loadable detector
    weights = tmp_path / "corrected.pt"
    result = train_detector(tmp_path / "ours", weights, train=DetectorTrainConfig(
        epochs=2, batch_size=2, threads=1), progress=False)  # fmt: skip
    assert len(result["history"]) == 2 and np.isfinite(result["history"][-1]["train_loss"])
    detector = MarkerDetector.load(weights)
    assert detector.readings_batch(load_split(tmp_path / "ours", "val").images).shape == (3, 4)


def test_label_studio_round_trip_gives_exactly_the_corrected_boxes(reviewed, tmp_path):
    root, photos, summary = reviewed
    tasks = json.loads((root / "review" / "label_studio_tasks.json").read_text())
    # the person accepts each prediction as an annotation, moving or deleting some boxes
    for t, task in enumerate(tasks):
        result = [dict(r, value=dict(r["value"])) for r in task["predictions"][0]["result"]]
        if t == 0:
            result[0]["value"]["x"] += 0.4321
            result[0]["value"]["width"] = 3.125
        if t == 1:
            result = result[1:]
        task["annotations"] = [{"id": t + 1, "result": result, "was_cancelled": False}]
    # Label Studio's YOLO export (its converter's convert_to_yolo): classes in the order the
    # config lists them, notes.json, images/ with the upload prefix, labels/ per image
    export = tmp_path / "ls_export"
    (export / "images").mkdir(parents=True)
    (export / "labels").mkdir()
    classes = ["logo", "stop_button"]  # another order than ours: matched by name
    (export / "classes.txt").write_text("".join(c + "\n" for c in classes))
    notes = {"categories": [{"id": i, "name": c} for i, c in enumerate(classes)],
             "info": {"year": 2026, "version": "1.0", "contributor": "Label Studio"}}  # fmt: skip
    (export / "notes.json").write_text(json.dumps(notes))
    expected = {}
    for t, task in enumerate(tasks):
        source = root / "photos" / task["data"]["image"].split("photos/")[-1]
        name = f"{t:08x}-{source.stem}"
        (export / "images" / f"{name}.jpg").write_bytes(source.read_bytes())
        rows, expected[name] = [], {}
        for r in task["annotations"][0]["result"]:
            v = r["value"]
            cid = classes.index(v["rectanglelabels"][0])
            cx, cy = (v["x"] + v["width"] / 2) / 100, (v["y"] + v["height"] / 2) / 100
            rows.append(f"{cid} {cx} {cy} {v['width'] / 100} {v['height'] / 100}\n")
            ours = 0 if v["rectanglelabels"] == ["stop_button"] else 1
            expected[name][ours] = _xyxy(cx, cy, v["width"] / 100, v["height"] / 100)
        (export / "labels" / f"{name}.txt").write_text("".join(rows))
    report = import_export(export, tmp_path / "ours", split_seed=5)
    assert report["format"] == "label-studio-yolo"
    assert report["classes"] == {"stop_button": "stop_button", "logo": "logo"}
    _assert_imported_exactly(tmp_path / "ours", expected)


def test_colour_prelabeller_is_the_fallback_without_a_detector(reviewed, tmp_path):
    root, photos, _ = reviewed
    summary = prelabel_folder(root / "photos", tmp_path / "review", weights=None)
    assert summary["source"] == "colour" and summary["proposals"].scores is None
    tasks = json.loads((tmp_path / "review" / "label_studio_tasks.json").read_text())
    assert all("score" not in r for t in tasks for r in t["predictions"][0]["result"])
    assert tasks[0]["predictions"][0]["model_version"] == "colour-prelabeller"


def test_proposals_map_back_through_the_crop_rule_exactly(reviewed, tmp_path):
    import cv2

    root, photos, summary = reviewed
    tall = tmp_path / "tall"
    tall.mkdir()
    for path in photos.paths[:3]:  # the same photos with 120 px of sky and ground added: 4:3
        image = cv2.copyMakeBorder(cv2.imread(str(path)), 120, 120, 0, 0, cv2.BORDER_CONSTANT)
        cv2.imwrite(str(tall / f"{path.stem}.png"), image)
    cropped = propose_photos(tall, WEIGHTS, fit="crop")
    original = summary["proposals"]
    assert cropped.sizes == [(1280, 960)] * 3
    assert np.array_equal(cropped.found, original.found[:3])
    f = original.found[:3]
    shifted = original.boxes_px[:3] + [0, 120, 0, 120]
    # the photo is re-read from PNG, not the same JPEG decode path: allow a small difference
    np.testing.assert_allclose(cropped.boxes_px[f], shifted[f], atol=0.5)


def _annotated_tasks(root):
    """The person's work in Label Studio: predictions accepted, one box moved, one deleted,
    the last task not labelled at all."""
    tasks = json.loads((root / "review" / "label_studio_tasks.json").read_text())
    for t, task in enumerate(tasks[:-1]):
        result = [dict(r, value=dict(r["value"])) for r in task["predictions"][0]["result"]]
        if t == 0:
            result[0]["value"]["y"] -= 0.2468
        if t == 2:
            result = result[:1]
        task.update(id=t + 1, annotations=[
            {"id": 10 + t, "result": result, "was_cancelled": False,
             "updated_at": "2026-12-15T06:00:00Z"},
            {"id": 90 + t, "result": [], "was_cancelled": True},
        ])  # fmt: skip
    return tasks


def _expected_from(tasks):
    expected = {}
    for task in tasks[:-1]:
        name = task["data"]["image"].split("/")[-1][: -len(".jpg")]
        expected[name] = {}
        for r in task["annotations"][0]["result"]:
            v = r["value"]
            k = 0 if v["rectanglelabels"] == ["stop_button"] else 1
            x0, y0 = v["x"] / 100, v["y"] / 100
            expected[name][k] = np.array([x0, y0, x0 + v["width"] / 100, y0 + v["height"] / 100])
    return expected


@pytest.mark.parametrize("flavour", ["JSON", "JSON-MIN"])
def test_label_studio_json_export_round_trip_is_exact(reviewed, tmp_path, flavour):
    root, photos, summary = reviewed
    tasks = _annotated_tasks(root)
    if flavour == "JSON-MIN":  # Label Studio's converter: one record per annotated task
        records = [{"image": t["data"]["image"], "id": t["id"],
                    "label": [dict(r["value"], original_width=r["original_width"],
                                   original_height=r["original_height"])
                              for r in t["annotations"][0]["result"]],
                    "annotation_id": t["annotations"][0]["id"]} for t in tasks[:-1]]  # fmt: skip
    else:
        records = tasks
    export = tmp_path / "project-1-at-2026-12-15-06-00.json"
    export.write_text(json.dumps(records, indent=2))
    # the tasks' URLs are /data/local-files/?d=photos/NAME: the document root is `root`
    report = import_export(export, tmp_path / "ours", image_dir=root, split_seed=3)
    assert report["format"] == "label-studio-json"
    assert report["unlabelled_tasks_left_out"] == (1 if flavour == "JSON" else 0)
    expected = _expected_from(tasks)
    _assert_imported_exactly(tmp_path / "ours", expected)


def test_label_studio_json_errors_name_the_task_line(reviewed, tmp_path):
    root, _, _ = reviewed
    tasks = _annotated_tasks(root)
    tasks[1]["annotations"][0]["result"][0]["value"]["rotation"] = 15
    export = tmp_path / "export.json"
    text = json.dumps(tasks, indent=2)
    export.write_text(text)
    line = text[: text.index('"data"', text.index('"data"') + 1)].count("\n")  # task 2's "{"
    with pytest.raises(LabelError, match=rf"export\.json, line {line} \(task 2\): .*rotated by 15"):
        import_export(export, tmp_path / "ours", image_dir=root)
    tasks[1]["data"]["image"] = "/data/upload/3/0badf00d-missing.jpg"
    export.write_text(json.dumps(tasks, indent=2))
    with pytest.raises(
        LabelError, match=r"\(task 2\): the task's image .*missing\.jpg.* not found"
    ):
        import_export(export, tmp_path / "ours", image_dir=root)
