"""Each numbered notebook: committed clean, and executed by papermill with small parameters,
with assertions on the figures it records (the Recommenders pattern)."""

import ast
import json

import nbformat
import pytest

from mowerlib.notebooks import NOTEBOOK_DIR, NOTEBOOKS, run_notebook

NOTEBOOK_FILES = sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.ipynb"))


def test_every_notebook_is_registered_for_reproduction():
    assert [p.name for p in NOTEBOOK_FILES] == [spec.name for spec in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOK_FILES, ids=lambda p: p.name)
def test_notebook_is_committed_clean_and_follows_the_skeleton(path):
    nb = nbformat.read(path, as_version=4)
    code_cells = [c for c in nb.cells if c.cell_type == "code"]
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")
    for cell in code_cells:
        assert cell.outputs == [] and cell.execution_count is None, "commit without outputs"
        tree = ast.parse(cell.source)
        defs = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.ClassDef)]
        assert not defs, "no function or class definitions in notebooks"
    tagged = [c for c in code_cells if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1
    names = [t.id for n in ast.parse(tagged[0].source).body if isinstance(n, ast.Assign)
             for t in n.targets]  # fmt: skip
    assert names and all(name.isupper() for name in names) and "RESULTS_DIR" in names
    assert "write_json_atomic" in code_cells[-1].source  # the last cell records the figures


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """Run notebooks once per module with smoke parameters; results in a temporary dir."""
    out = tmp_path_factory.mktemp("nb")
    cache = {}

    def run(stem):
        if stem not in cache:
            spec = next(s for s in NOTEBOOKS if s.stem == stem)
            cache[stem] = run_notebook(spec, out, out / "executed", smoke=True)
        return cache[stem], out

    return run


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
