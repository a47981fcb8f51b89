"""The README's headline over seeds equals results/multiseed/summary.json (the claim, the
Table I cells and their intervals), so a rerun of the sweep cannot leave it stale."""

import json
import re

from mowerlib.results import PROJECT_ROOT

SUMMARY = json.loads((PROJECT_ROOT / "results" / "multiseed" / "summary.json").read_text())
README = (PROJECT_ROOT / "README.md").read_text()
HEADLINE = README[README.index("## The result over five seeds"):README.index("## Set-up")]


def test_the_claim_over_seeds_is_the_summary():
    k, n = SUMMARY["seeds_at_or_below_paper_in_every_cell"], SUMMARY["n_seeds"]
    assert f"**{k} of {n}" in HEADLINE
    success = SUMMARY["success"]
    assert f"{success['k']}/{success['n']}" in HEADLINE
    below = all(SUMMARY["table1"][r][c]["ci_high"] <= SUMMARY["table1"][r][c]["paper"]
                for r in ("max_abs", "mae", "rmse") for c in ("x_cm", "y_cm", "theta_deg"))
    assert ("Every cell's 95 % interval lies at or below the paper's" in HEADLINE) == below


def test_the_headline_table_is_the_summary():
    rows = {"Max Abs. Error": "max_abs", "Mean Abs. Error": "mae", "RMSE": "rmse"}
    found = 0
    for line in HEADLINE.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] not in rows:
            continue
        found += 1
        for col, text in zip(("x_cm", "y_cm", "theta_deg"), cells[1:], strict=True):
            cell = SUMMARY["table1"][rows[cells[0]]][col]
            mean, low, high, paper = map(float, re.match(
                r"([\d.]+) \[([\d.]+), ([\d.]+)\] \(([\d.]+)\)", text).groups())
            assert (mean, low, high) == tuple(round(cell[k], 2)
                                              for k in ("mean", "ci_low", "ci_high")), text
            assert paper == cell["paper"]
    assert found == 3
