"""Progress lines under papermill, and records that hold no machine paths."""

import json

import pytest

from mowerlib.notebooks import NOTEBOOKS, smoke_parameters
from mowerlib.progress import ENV_VAR, LineProgress, progress
from mowerlib.results import (
    PROJECT_ROOT,
    SCRATCH_DIR,
    notebook_results_dir,
    repo_path,
    repo_relative,
    write_json_atomic,
)


def test_line_progress_prints_a_line_per_tenth_and_a_summary(capsys):
    bar = LineProgress(total=1000, desc="detector", unit="step")
    for _ in range(1000):
        bar.update(1)
    bar.set_postfix(loss="0.123")
    bar.close()
    bar.close()  # a second close prints nothing more
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 10  # 10 %, ..., 90 % and the summary
    assert lines[0].startswith("detector: 100/1,000 (10 %) step in ")
    assert lines[-1].startswith("detector: done, 1,000/1,000 (100 %) step in ")
    assert lines[-1].endswith("loss=0.123")
    assert "%" in lines[4] and "0%" not in "".join(lines)


def test_line_progress_scales_large_counts(capsys):
    bar = LineProgress(total=13_500_000, desc="curriculum", unit="step", unit_scale=True)
    bar.update(13_500_000)
    bar.close()
    assert capsys.readouterr().out.splitlines()[-1].startswith(
        "curriculum: done, 13.50M/13.50M (100 %) step")


def test_progress_is_lines_under_papermill_and_a_bar_otherwise(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "lines")
    assert isinstance(progress(total=3, disable=True), LineProgress)
    monkeypatch.delenv(ENV_VAR)
    bar = progress(total=3, disable=True)
    assert not isinstance(bar, LineProgress) and type(bar).__module__.startswith("tqdm")


def test_repo_relative_rewrites_paths_inside_the_repository_only(tmp_path):
    inside = PROJECT_ROOT / "results" / "agent.pt"
    record = {"agent": inside, "dirs": [str(PROJECT_ROOT / "data" / "x"), str(tmp_path)],
              "command": f"python benchmarks/a.py --agent {inside}", "n": 3, "root": PROJECT_ROOT}
    assert repo_relative(record) == {
        "agent": "results/agent.pt", "dirs": ["data/x", str(tmp_path)],
        "command": "python benchmarks/a.py --agent results/agent.pt", "n": 3, "root": "."}
    sibling = str(PROJECT_ROOT) + "2/results"  # another folder whose name starts the same
    assert repo_relative(sibling) == sibling
    assert repo_path("results/agent.pt") == inside and repo_path(tmp_path) == tmp_path


def test_written_records_hold_repository_relative_paths(tmp_path):
    path = write_json_atomic(tmp_path / "r.json", {"checkpoint": PROJECT_ROOT / "results" / "a"})
    assert json.loads(path.read_text()) == {"checkpoint": "results/a"}


def test_interactive_notebook_runs_write_to_scratch(tmp_path):
    assert notebook_results_dir(None, "03_hardware_evaluation") == (
        SCRATCH_DIR / "03_hardware_evaluation")
    assert SCRATCH_DIR.relative_to(PROJECT_ROOT).as_posix() == "results/scratch"
    ignored = (PROJECT_ROOT / ".gitignore").read_text().splitlines()
    assert "results/scratch/" in ignored
    assert notebook_results_dir("results", "x") == PROJECT_ROOT / "results"
    assert notebook_results_dir(tmp_path / "out", "x") == tmp_path / "out"


def test_smoke_parameters_by_stem_or_name():
    spec = NOTEBOOKS[3]
    assert smoke_parameters(spec.stem) == smoke_parameters(spec.name) == spec.smoke_parameters
    with pytest.raises(ValueError, match="unknown notebook '05_nothing'; known: "):
        smoke_parameters("05_nothing")


def test_no_committed_result_holds_a_machine_path():
    """`git grep "/tmp/\\|/home/" -- results` finds nothing: records, executed notebooks and
    checkpoints hold repository-relative paths (benchmarks/relative_paths.py repaired the old
    ones)."""
    import subprocess

    if not (PROJECT_ROOT / ".git").exists():
        pytest.skip("not a git checkout: the committed files are not known")
    found = subprocess.run(["git", "grep", "-l", "-E", "/tmp/|/home/|/root/|/work/", "--",
                            "results"],
                           cwd=PROJECT_ROOT, capture_output=True, text=True)  # fmt: skip
    assert found.returncode in (0, 1), found.stderr
    offenders = found.stdout.split()
    assert offenders == [], f"machine paths in {offenders}: run benchmarks/relative_paths.py"
