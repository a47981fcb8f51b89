"""Each numbered notebook: committed clean, and executed by papermill with small parameters,
with assertions on the figures it records (the Recommenders pattern)."""

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest
from IPython.core.inputtransformer2 import TransformerManager

from mowerlib.evaluate import run
from mowerlib.notebooks import NOTEBOOK_DIR, NOTEBOOKS, run_notebook
from mowerlib.report import table1_markdown


def _read_notebook(path, as_version=4):
    """nbformat.read, imported here: nbformat pulls in jsonschema's format checkers, several
    seconds of the suite's collection."""
    import nbformat

    return nbformat.read(path, as_version=as_version)


def approx_table(table: dict) -> dict:
    """A Table I (row → column → value) to compare with ==, each value to 1e-12."""
    return {row: {col: pytest.approx(v, rel=1e-12) for col, v in cols.items()}
            for row, cols in table.items()}  # fmt: skip


NOTEBOOK_FILES = sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.ipynb"))


def test_every_notebook_is_registered_for_reproduction():
    assert [p.name for p in NOTEBOOK_FILES] == [spec.name for spec in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOK_FILES, ids=lambda p: p.name)
def test_notebook_is_committed_clean_and_follows_the_skeleton(path):
    nb = _read_notebook(path, as_version=4)
    code_cells = [c for c in nb.cells if c.cell_type == "code"]
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")
    for cell in nb.cells:  # a literal backslash-n renders as text in JupyterLab
        assert cell.cell_type != "markdown" or "\\n" not in cell.source, cell.source[:80]
    for cell in code_cells:
        assert cell.outputs == [] and cell.execution_count is None, "commit without outputs"
        tree = ast.parse(TransformerManager().transform_cell(cell.source))  # magics allowed
        defs = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.ClassDef)]
        assert not defs, "no function or class definitions in notebooks"
    tagged = [c for c in code_cells if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1
    names = parameter_names(next(s for s in NOTEBOOKS if s.name == path.name))
    assert names and all(name.isupper() for name in names) and "RESULTS_DIR" in names
    assert "write_json_atomic" in code_cells[-1].source  # the last cell records the figures


# A cell that draws: pyplot's show, a library figure function, or a displayed image file.
DRAWS = re.compile(r"plt\.show\(\)|\b(draw_fig6|plot_robustness|plot_training_curves|"
                   r"draw_frames_beside|draw_transfer_gap)\(|display\(Image\(")
# What identifies each notebook's rendered tables in its HTML (Table I: the error measures)
TABLES = {
    "00_simulator": [],
    "01_labeling_and_detector": ["mAP@0.5"],
    "02_curriculum_training": ["Mean Abs. Error"],
    "03_hardware_evaluation": ["Mean Abs. Error", "MAE θ°"],
    "04_mujoco_hardware": ["MAE θ°"],
}
RESULTS_NOTEBOOKS = Path(__file__).resolve().parents[1] / "results" / "notebooks"


def reading_problems(path: Path) -> list[str]:
    """What a reader of the executed notebook at `path` would not see as meant, from its
    nbconvert HTML: a drawing cell without an image, markdown rendering a literal backslash-n,
    a table printed as text instead of an HTML table, an error output."""
    from nbconvert import HTMLExporter
    from nbconvert.filters.markdown import markdown2html

    nb = _read_notebook(path, as_version=4)
    html, _ = HTMLExporter().from_notebook_node(nb)
    problems = []
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "markdown" and "\\n" in markdown2html(cell.source):
            problems.append(f"cell {i}: markdown renders a literal \\n")
        if cell.cell_type != "code":
            continue
        kinds = [o.output_type for o in cell.outputs]
        if "error" in kinds:
            problems.append(f"cell {i}: error output")
        images = [o for o in cell.outputs if "image/png" in o.get("data", {})]
        if DRAWS.search(cell.source) and not images:
            problems.append(f"cell {i} draws but shows no image: {cell.source[:60]!r}")
    tables = re.findall(r"<table.*?</table>", html, flags=re.S)
    for marker in TABLES[path.stem]:
        if not any(marker in t for t in tables):
            problems.append(f"no HTML table shows {marker!r}")
    if "|---|" in html:
        problems.append("a Markdown table printed as text")
    return problems


@pytest.mark.parametrize("stem", sorted(TABLES))
def test_committed_executed_notebook_reads_well(stem):
    path = RESULTS_NOTEBOOKS / f"{stem}.ipynb"
    assert path.exists(), f"{path} is the reader's record: `make reproduce` writes it"
    assert path.stat().st_size < 4_000_000, f"{path}: {path.stat().st_size:,} bytes"
    nb = _read_notebook(path, as_version=4)
    assert all(c.execution_count for c in nb.cells if c.cell_type == "code"), "not executed"
    assert reading_problems(path) == []


def parameter_names(spec) -> list[str]:
    nb = _read_notebook(NOTEBOOK_DIR / spec.name, as_version=4)
    cell = next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))
    return [t.id for n in ast.parse(cell.source).body if isinstance(n, ast.Assign)
            for t in n.targets]  # fmt: skip


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """Run notebooks once per module with smoke parameters; results in a temporary dir."""
    out = tmp_path_factory.mktemp("nb")
    cache = {}

    def execute(stem):
        if stem not in cache:
            spec = next(s for s in NOTEBOOKS if s.stem == stem)
            names = parameter_names(spec)
            extra = {"DATA_DIR": str(out / "data")} if "DATA_DIR" in names else {}
            if "LOG_DIR" in names:
                extra["LOG_DIR"] = str(out / "logs")
            cache[stem] = run_notebook(spec, out, out / "executed", smoke=True, parameters=extra)
            assert reading_problems(out / "executed" / spec.name) == []
        return cache[stem], out

    return execute


@pytest.mark.notebook
def test_notebook_00_simulator(executed):
    record, out = executed("00_simulator")
    assert json.loads((out / "00_simulator.json").read_text())["check_env_passed"] is True
    assert record["envelope"]["all_in_view"] is True
    assert record["envelope"]["n_poses"] == 45 + 5 * 5
    assert record["envelope"]["min_margin_px"] > 5
    assert record["pose_estimate"]["max_error_mm"] <= 1.0
    assert record["pose_estimate"]["max_error_deg"] <= 0.1
    assert record["seeded_resets_equal"] is True
    straight = record["straight_drive"]
    assert straight["2"]["final_reward"] == 150.0 and straight["1"]["final_reward"] == 0.0
    assert all(s["docked"] and s["steps"] == 100 for s in straight.values())
    assert record["benchmark"]["vector_env_steps_per_s"]["1024"] > 0
    for fig in record["figures"]:
        assert (out / fig).stat().st_size > 10_000
    assert (out / "executed" / "00_simulator.ipynb").exists()


@pytest.mark.notebook
def test_notebook_01_labeling_and_detector(executed):
    record, out = executed("01_labeling_and_detector")
    assert record["n_train_images"] == 80 and record["n_test_images"] == 24
    for style in ("sim", "field"):
        assert record["training"][style]["epochs_run"] == 2
        assert (out / record["weights"][style]).stat().st_size > 10_000
        losses = (out / f"detector-{style}-loss.csv").read_text().splitlines()
        assert len(losses) == 3  # header + 2 epochs
    for m in record["metrics"].values():
        assert m["n_images"] == 24 and m["n_markers_present"] + m["n_markers_absent"] == 48
    # the recorded figures are the ones the written weights give on the written test set
    from mowerlib.detect.infer import MarkerDetector
    from mowerlib.detect.labels import load_split
    from mowerlib.detect.metrics import evaluate_detector

    again = evaluate_detector(MarkerDetector.load(out / record["weights"]["sim"]),
                              load_split(record["datasets"]["sim_test"], "all"))  # fmt: skip
    recorded = record["metrics"]["sim detector, sim test"]
    assert again["map50"] == pytest.approx(recorded["map50"], abs=1e-9)
    assert again["miss_rate"] == pytest.approx(recorded["miss_rate"], abs=1e-9)
    for k in ("stop_button", "logo"):  # a box within 2 px was proposed first
        assert record["prelabel"][k]["within_2px_rate"] <= record["prelabel"][k]["proposed_rate"]
    assert all(v["median_ms"] > 0 for v in record["inference_ms"].values())
    for fig in ("fig5_labelled_samples.png", "prelabel_review_sheet.png",
                "detector_loss_curves.png", "detector_center_error_hist.png"):  # fmt: skip
        assert (out / "figures" / fig).stat().st_size > 10_000


@pytest.mark.notebook
def test_notebook_02_curriculum_training(executed):
    record, out = executed("02_curriculum_training")
    assert record["phase_env_steps"] and len(record["phase_env_steps"]) == 4
    assert all(steps >= 6000 for steps in record["phase_env_steps"])  # each budget was spent
    # the recorded Table I and success rate are the saved agent's, measured again here
    again = run("paper90", "training", out / "agent.pt")
    assert record["paper90_perfect"]["n_trials"] == again["n_trials"] == 90
    assert record["paper90_perfect"]["success_rate"] == again["success_rate"]
    assert record["paper90_perfect"]["table1"] == approx_table(again["table1"])
    assert record["wall_clock_s"] > 0
    assert (out / "agent.pt").stat().st_size > 1000
    assert (out / "figures" / "fig4_training_curves.png").stat().st_size > 10_000


@pytest.mark.notebook
def test_notebook_03_hardware_evaluation(executed):
    record, out = executed("03_hardware_evaluation")
    assert record["n_trials"] == 3 and record["protocol"] == "random"
    assert set(record["comparison"]) == {
        "paper (hardware)",
        "DDQN + field detector + reality model",
        "DDQN + perfect readings",
        "P-controller + field detector + reality model",
    }
    assert set(record["robustness"]) == {"reading noise", "dropped detections", "latency",
                                         "slip", "camera mounting"}  # fmt: skip
    dock = record["docking"]  # the docking behaviour's trials, their own file per trial
    assert dock["n_trials"] == 3 and 0.0 <= dock["charging_rate_first"] <= dock["charging_rate"]
    rows = (out / "evaluation" / "ddqn_dock_behaviour" / "docking.csv").read_text().splitlines()
    assert len(rows) == 4 and sum(r.split(",")[1] == "1" for r in rows[1:]) == round(
        3 * dock["charging_rate"])
    for entry in record["robustness"].values():
        assert entry["controllers"] == ["DDQN", "P-controller"]
        assert all(len(entry[name]) == 2 for name in entry["controllers"])
    for fig in record["figures"]:
        assert (out / fig).stat().st_size > 10_000
    # the recorded Table I is the one the written trials give, and the table file shows it
    main = out / "evaluation" / "ddqn_field_detector"
    trials = np.genfromtxt(main / "trials.csv", delimiter=",", names=True, dtype=None,
                           encoding="utf-8")  # fmt: skip
    assert len(trials) == record["n_trials"] == 3
    errors = {"x_cm": trials["x_error_cm"], "y_cm": trials["y_error_cm"],
              "theta_deg": trials["theta_error_deg"]}  # fmt: skip
    for col, e in errors.items():
        assert record["table1"]["max_abs"][col] == pytest.approx(np.abs(e).max(), rel=1e-5)
        assert record["table1"]["mae"][col] == pytest.approx(np.abs(e).mean(), rel=1e-5)
        assert record["table1"]["rmse"][col] == pytest.approx(np.sqrt((e**2).mean()), rel=1e-5)
    assert record["success_rate"] == pytest.approx(trials["success"].mean())
    written = (main / "table1.md").read_text()
    assert written == table1_markdown(record["table1"], "ddqn_field_detector")


@pytest.mark.notebook
def test_notebook_04_mujoco_hardware(executed):
    pytest.importorskip("mujoco")
    record, out = executed("04_mujoco_hardware")
    assert record["protocol"] == "random" and record["n_test_images"] == 12
    assert set(record["transfer_gap"]) == {"field detector", "MuJoCo detector"}
    mujoco_detector = record["transfer_gap"]["MuJoCo detector"]
    assert mujoco_detector["map50"] > 0.5, record["transfer_gap"]
    assert len(record["table1"]) == 3
    for name, evaluation in record["table1"].items():
        assert evaluation["n_trials"] == 2 and 0.0 <= evaluation["success_rate"] <= 1.0, name
    for folder in ("eval-flat", "eval-bumpy", "eval-p-controller"):
        trials = out / "mujoco" / folder / "trials.csv"
        assert len(trials.read_text().splitlines()) == 3, trials  # a header and 2 trials
    for fig in record["figures"]:
        assert (out / fig).stat().st_size > 10_000, fig
