"""benchmarks/tuning/loop.py as a user runs it: a study's record, and its usage errors."""

import json
import subprocess
import sys

from mowerlib.results import PROJECT_ROOT

LOOP = PROJECT_ROOT / "benchmarks" / "tuning" / "loop.py"
AGENT = "results/multiseed/points/seed=0-*/agent/agent.pt"


def _run(*args):
    return subprocess.run([sys.executable, str(LOOP), *args], cwd=PROJECT_ROOT,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_a_study_under_a_changed_reality_names_it_and_the_drops_cost_docking(tmp_path):
    common = ["--field", "max_missed_in_row", "--values", "3", "--seeds", "11", "--n", "4",
              "--agent", AGENT, "--detector", "none"]  # fmt: skip
    harsh, plain = tmp_path / "harsh.json", tmp_path / "plain.json"
    done = _run(*common, "--reality-set", "drop_probability=0.9", "--json", str(harsh))
    assert done.returncode == 0, done.stderr
    assert _run(*common, "--json", str(plain)).returncode == 0
    harsh, plain = json.loads(harsh.read_text()), json.loads(plain.read_text())
    assert harsh["reality"] == {"default": {"drop_probability": 0.9}}
    assert plain["reality"] == "default" and harsh["complete"] and plain["complete"]
    # both markers lost in 81 % of the frames: three such frames in a row stop the mower
    assert plain["rows"][0]["mean_success_rate"] == 1.0
    assert harsh["rows"][0]["mean_success_rate"] < 0.5


def test_a_misspelt_or_out_of_range_reality_field_is_a_usage_error_that_says_so(tmp_path):
    base = ["--field", "max_missed_in_row", "--values", "3", "--json", str(tmp_path / "r.json")]
    misspelt = _run(*base, "--reality-set", "drop_probabilty=0.4")
    assert misspelt.returncode == 2
    assert "'drop_probabilty' is not a RealityConfig field" in misspelt.stderr
    assert "drop_probability" in misspelt.stderr.split("the fields:")[1]
    wide = _run(*base, "--reality-set", "drop_probability=1.4")
    assert wide.returncode == 2 and "must be in [0, 1], got 1.4" in wide.stderr
    assert _run(*base, "--set", "slow_zone_mode").returncode == 2  # no '='
    assert not (tmp_path / "r.json").exists()
