"""The figures the README and docs/ quote from committed records equal those records.

- The README's headline over seeds equals `results/multiseed/summary.json` (the claim, the
  Table I cells and their intervals), so a rerun of the sweep cannot leave it stale.
- Every other quoted figure carries a marker right after it,
  `<!-- record: results/x.json#key.path FMT -->` (hidden when rendered): the test reads the
  record at the key path (dots between keys, list indices as numbers; for a CSV record a row
  index, negative from the end, then a column), renders it with FMT and compares it with the
  number just before the marker. FMT is a format spec (`.2f`, `d`), optionally after steps
  separated by colons: `*100:.1f` (a rate as a percentage), `/60:.1f` (seconds as minutes),
  `~3:,.0f` (three significant figures, thousands separated).
- After a reproduction that changes records, `python tests/test_readme.py --rewrite` puts the
  marked figures back in line and lists each change (the prose around them is the reader's).
- The prose claims about those records ("at or below the paper in every cell", "the
  P-controller is at or below it in all six X and Y cells", ...) are listed in `_claims` with
  the comparison that bears each out: a claim still in its document must still be true, so a
  reproduction that turns one false fails here, naming the sentence.
- A figure the README quotes that looks measured (a decimal, or a number with a unit of time,
  percent, degrees, centimetres or pixels) must carry a record marker, or a
  `<!-- source: … -->` marker saying where it comes from when no committed record holds it.
"""

import csv
import json
import re
from pathlib import Path

import pytest

from mowerlib.results import PROJECT_ROOT

SUMMARY = json.loads((PROJECT_ROOT / "results" / "multiseed" / "summary.json").read_text())
README_PATH = PROJECT_ROOT / "README.md"
README = README_PATH.read_text()
_START = README.index("## The result over five seeds")
HEADLINE = README[_START:README.index("\n## ", _START + 1)]
DOCS = [README_PATH, *sorted((PROJECT_ROOT / "docs").glob("*.md"))]

MARKER = re.compile(r"<!--\s*record:\s*(?P<file>[^#\s]+)#(?P<path>.+?)\s+(?P<fmt>\S+)\s*-->")
SOURCE = re.compile(r"<!--\s*source:[^>]*-->")
NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?")
GAP = 16  # at most this many characters, none a digit, between a figure and its marker
UNIT = re.compile(r"\s?(?:s\b|min\b|ms\b|%|°|cm\b|px\b|k/s|/s\b|×)")
NOT_FROM_A_RECORD = {  # README phrases with a unit that are definitions, not measurements
    "Python 3.11": "the Python version the set-up needs",
    "95 %": "the confidence level of the intervals",
    "100 %": "the upper end of the Wilson interval of 450/450",
}


def test_the_claim_over_seeds_is_the_summary():
    k, n = SUMMARY["seeds_at_or_below_paper_in_every_cell"], SUMMARY["n_seeds"]
    assert f"**{k} of {n}" in HEADLINE
    success = SUMMARY["success"]
    assert f"{success['k']}/{success['n']}" in HEADLINE
    below = all(SUMMARY["table1"][r][c]["ci_high"] <= SUMMARY["table1"][r][c]["paper"]
                for r in ("max_abs", "mae", "rmse") for c in ("x_cm", "y_cm", "theta_deg"))
    assert ("Every cell's 95 % interval lies at or below the paper's" in HEADLINE) == below


def test_the_mujoco_claim_over_seeds_is_its_summary():
    k, n = MUJOCO["seeds_at_or_below_paper_in_every_cell"], MUJOCO["n_seeds"]
    assert f"and {k} of {n} seeds at or below it in every cell" in " ".join(HEADLINE.split())
    rows, cols = {"max_abs": "max", "mae": "MAE", "rmse": "RMSE"}, {"x_cm": "X", "y_cm": "Y",
                                                                     "theta_deg": "θ"}  # fmt: skip
    over = [f"{rows[r]} {cols[c]}'s" for r in rows for c in cols
            if MUJOCO["table1"][r][c]["ci_high"] > MUJOCO["table1"][r][c]["paper"]]  # fmt: skip
    claim = "every cell's 95 % interval at or below the paper's"
    text = " ".join(HEADLINE.split())
    assert claim in text
    if over:  # the cells above named right after the claim
        assert f"{claim} but {' and '.join(over)}" in text, over
    else:
        assert f"{claim} but" not in text


MUJOCO = json.loads((PROJECT_ROOT / "results" / "mujoco" / "multiseed" / "summary.json")
                    .read_text())  # fmt: skip


@pytest.mark.parametrize("prefix, summary", [("", SUMMARY), ("MuJoCo: ", MUJOCO)],
                         ids=["kinematic", "mujoco"])
def test_the_headline_table_is_the_summary(prefix, summary):
    rows = {f"{prefix}{k}": v for k, v in
            {"Max Abs. Error": "max_abs", "Mean Abs. Error": "mae", "RMSE": "rmse"}.items()}
    found = 0
    for line in HEADLINE.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] not in rows:
            continue
        found += 1
        for col, text in zip(("x_cm", "y_cm", "theta_deg"), cells[1:], strict=True):
            cell = summary["table1"][rows[cells[0]]][col]
            mean, low, high, paper = map(float, re.match(
                r"([\d.]+) \[([\d.]+), ([\d.]+)\] \(([\d.]+)\)", text).groups())
            assert (mean, low, high) == tuple(round(cell[k], 2)
                                              for k in ("mean", "ci_low", "ci_high")), text
            assert paper == cell["paper"]
    assert found == 3


def _prose(path: Path) -> str:
    """`path`'s text without record markers, its whitespace runs as single spaces."""
    return " ".join(re.sub(r"<!--.*?-->", "", path.read_text(), flags=re.S).split())


def _claims():
    """(document, phrase, whether the records bear it out) for the prose claims about records
    that a reproduction regenerates: a phrase that stays in the text must stay true."""
    hw = json.loads((PROJECT_ROOT / "results" / "03_hardware_evaluation.json").read_text())
    mj = json.loads((PROJECT_ROOT / "results" / "04_mujoco_hardware.json").read_text())
    cells = [(r, c) for r in ("max_abs", "mae", "rmse") for c in ("x_cm", "y_cm", "theta_deg")]
    paper = hw["comparison"]["paper (hardware)"]["table1"]
    ddqn = hw["comparison"]["DDQN + field detector + reality model"]["table1"]
    p_ctl = hw["comparison"]["P-controller + field detector + reality model"]["table1"]
    flat = mj["table1"]["DDQN + MuJoCo detector, flat"]["table1"]
    bumps = mj["table1"]["DDQN + MuJoCo detector, bumps 1 cm"]["table1"]
    p_flat = mj["table1"]["P-controller + MuJoCo detector, flat"]["table1"]
    xy = [(r, c) for r, c in cells if c != "theta_deg"]
    p_lower = [("mae", "x_cm"), ("rmse", "x_cm")]
    th = [(r, "theta_deg") for r in ("max_abs", "mae", "rmse")]
    half = [(r, c) for r, c in cells if not hw["at_or_below_half_paper"][r][c]]
    over_flat = [(r, c) for r, c in cells if flat[r][c] > paper[r][c]]
    over_bumps = [(r, c) for r, c in cells if bumps[r][c] > paper[r][c]]
    rob = hw["robustness"]

    def docks_all(factor, up_to):
        levels = rob[factor]["levels"]
        return all(trial["success_rate"] == 1.0 for ctl in ("DDQN", "P-controller")
                   for level, trial in zip(levels, rob[factor][ctl], strict=True)
                   if level <= up_to)

    def success(factor, ctl, i):
        return rob[factor][ctl][i]["success_rate"]

    ev, mu = PROJECT_ROOT / "docs" / "evaluation.md", PROJECT_ROOT / "docs" / "mujoco.md"
    rd = README_PATH
    tr = json.loads((PROJECT_ROOT / "results" / "transfer" / "summary.json").read_text())

    def group(world, label):
        return tr["worlds"][world]["groups"][label]

    dq_k, dq_m = (group(w, "controller=ddqn,loop=default") for w in ("kinematic", "mujoco"))
    p_k, p_m = (group(w, "controller=p-controller,loop=default") for w in ("kinematic", "mujoco"))

    def lower(a, b, row):  # a's five-seed mean below b's in the θ cell of `row`
        return a["table1"][row]["theta_deg"]["mean"] < b["table1"][row]["theta_deg"]["mean"]

    tc = json.loads((PROJECT_ROOT / "results" / "transfer_coast" / "summary.json").read_text())
    plain_k = tc["worlds"]["kinematic"]["groups"]["controller=ddqn,loop=plain"]
    plain_m = tc["worlds"]["mujoco"]["groups"]["controller=ddqn,loop=plain"]
    mean_k = {(r, c): plain_k["table1"][r][c]["mean"] for r, c in cells}
    commands = [
        (rd, "every seed docks every trial in the kinematic world",
         plain_k["success"]["per_seed"] == [1.0] * 5),
        (rd, "with every X and θ cell's mean at or below the paper's and max Y too",
         all(mean_k[r, c] <= paper[r][c] for r, c in cells if c != "y_cm")
         and mean_k["max_abs", "y_cm"] <= paper["max_abs"]["y_cm"]),
        (rd, "MAE and RMSE Y stay above it",
         all(mean_k[r, "y_cm"] > paper[r]["y_cm"] for r in ("mae", "rmse"))
         and 1.0 < mean_k["mae", "y_cm"] < 2.0),  # the stop rule's floor: 1-2 cm past the line
        (rd, "its max θ above the paper's",
         plain_m["table1"]["max_abs"]["theta_deg"]["mean"] > paper["max_abs"]["theta_deg"]),
    ]
    transfer = commands + [
        (rd, "every cell's 95 % interval stays at or below the paper's, as in the headline",
         dq_k["success"]["k"] == dq_k["success"]["n"]
         and all(dq_k["table1"][r][c]["ci_high"] <= paper[r][c] for r, c in cells)),
        (rd, "the interval of max X reaches above the paper's",
         dq_m["table1"]["max_abs"]["x_cm"]["ci_high"] > paper["max_abs"]["x_cm"]
         and dq_m["success"]["k"] == dq_m["success"]["n"] - 1),
        (rd, "it is better on max and RMSE θ and worse on MAE θ",
         lower(dq_k, p_k, "max_abs") and lower(dq_k, p_k, "rmse") and lower(p_k, dq_k, "mae")),
        (rd, "in MuJoCo the P-controller is better on all three θ cells",
         all(lower(p_m, dq_m, row) for row in ("max_abs", "mae", "rmse"))),
    ]
    ms = json.loads((PROJECT_ROOT / "results" / "mujoco" / "multiseed" / "summary.json")
                    .read_text())["table1"]  # fmt: skip
    over = [(r, c) for r, c in cells if ms[r][c]["ci_high"] > paper[r][c]]
    mujoco_multiseed = [
        (rd, "every cell's 95 % interval at or below the paper's but max X's",
         over == [("max_abs", "x_cm")]),
        (mu, "at or below the paper's hardware figure but max X's", over == [("max_abs", "x_cm")]),
        (mu, "its max θ", ms["max_abs"]["theta_deg"]["values"][0] <= paper["max_abs"]["theta_deg"]),
        (mu, "just below the paper's 1.533°",
         ms["mae"]["theta_deg"]["values"][3] < paper["mae"]["theta_deg"]),
    ]
    return transfer + mujoco_multiseed + [
        (ev, "the DDQN agent of seed 0 is at or below the paper's hardware figure in every cell",
         all(hw["at_or_below_paper"][r][c] for r, c in cells)),
        (ev, "at or below half of it in every cell (max θ", half == []),
        (ev, "is at or below the paper in every cell through the same loop, with smaller MAE X",
         all(p_ctl[r][c] <= paper[r][c] for r, c in cells)
         and p_ctl["mae"]["x_cm"] < ddqn["mae"]["x_cm"]),
        (ev, "All three θ cells are lower", all(ddqn[r][c] < p_ctl[r][c] for r, c in th)),
        (rd, "Heading: the agent is better.", all(ddqn[r][c] < p_ctl[r][c] for r, c in th)),
        (ev, "The P-controller is lower in two of the six X and Y",
         [(r, c) for r, c in xy if p_ctl[r][c] < ddqn[r][c]] == p_lower),
        (ev, "and the agent in the other four, the worst cases, MAE Y and RMSE Y",
         [(r, c) for r, c in xy if ddqn[r][c] < p_ctl[r][c]]
         == [("max_abs", "x_cm"), ("max_abs", "y_cm"), ("mae", "y_cm"), ("rmse", "y_cm")]),
        (rd, "The P-controller is lower in two of the six X and Y",
         [(r, c) for r, c in xy if p_ctl[r][c] < ddqn[r][c]] == p_lower),
        (rd, "the agent in the other four, the worst cases among them",
         [(r, c) for r, c in xy if ddqn[r][c] < p_ctl[r][c]]
         == [(r, c) for r, c in xy if (r, c) not in p_lower]),
        (rd, "the worst cases among them (max X",
         all(ddqn["max_abs"][c] < p_ctl["max_abs"][c] for c in ("x_cm", "y_cm"))),
        (ev, "the P-controller has the smaller worst case",
         p_flat["max_abs"]["theta_deg"] < flat["max_abs"]["theta_deg"]
         and p_flat["max_abs"]["x_cm"] < flat["max_abs"]["x_cm"]),
        (mu, "has the smaller worst case",
         p_flat["max_abs"]["theta_deg"] < flat["max_abs"]["theta_deg"]),
        (ev, "and it is lower in every X cell",
         all(p_flat[r]["x_cm"] < flat[r]["x_cm"] for r in ("max_abs", "mae", "rmse"))),
        (ev, "the agent is lower in MAE θ and RMSE θ",
         all(flat[r]["theta_deg"] < p_flat[r]["theta_deg"] for r in ("mae", "rmse"))),
        (ev, "the agent is lower in MAE Y and RMSE Y, the P-controller in max Y",
         all(flat[r]["y_cm"] < p_flat[r]["y_cm"] for r in ("mae", "rmse"))
         and p_flat["max_abs"]["y_cm"] < flat["max_abs"]["y_cm"]),
        (rd, "smaller worst heading",
         p_flat["max_abs"]["theta_deg"] < flat["max_abs"]["theta_deg"]),
        (rd, "and the smaller X errors",
         all(p_flat[r]["x_cm"] < flat[r]["x_cm"] for r in ("max_abs", "mae", "rmse"))),
        (rd, "the agent has the lower MAE θ",
         all(flat[r]["theta_deg"] < p_flat[r]["theta_deg"] for r in ("mae", "rmse"))),
        (rd, "and the lower MAE and RMSE Y",
         all(flat[r]["y_cm"] < p_flat[r]["y_cm"] for r in ("mae", "rmse"))),
        (mu, "In both, one cell is above the paper's hardware figure: max X",
         over_flat == over_bumps == [("max_abs", "x_cm")]),
        (ev, "neither holds on much longer",  # two starts of 50 at most between them
         abs(success("latency", "DDQN", 3) - success("latency", "P-controller", 3)) <= 0.04),
        (ev, "with less latency the P-controller docks every start where the agent does not",
         all(t["success_rate"] == 1.0 for t in rob["latency"]["P-controller"][:3])
         and not all(t["success_rate"] == 1.0 for t in rob["latency"]["DDQN"][:3])),
        (rd, "at none and two periods the P-controller docks every start and the agent does not",
         all(success("latency", "P-controller", i) == 1.0 for i in (0, 2))
         and all(success("latency", "DDQN", i) < 1.0 for i in (0, 2))),
        (ev, "detections dropped the agent docks slightly more",
         success("dropped detections", "DDQN", 3)
         > success("dropped detections", "P-controller", 3)),
        (ev, "smaller worst-case lateral and along-track errors",
         all(ddqn["max_abs"][c] < p_ctl["max_abs"][c] for c in ("x_cm", "y_cm"))),
        (ev, "both controllers dock every start with slip up to 40 %", docks_all("slip", 0.4)),
        (ev, "camera mounting errors up to 24 mm / 1.6°", docks_all("camera mounting", 8)),
        (ev, "with reading noise up to 1 px", docks_all("reading noise", 1)),
        (ev, "At 0–2 periods the P-controller docks every start and the agent",
         all(t["success_rate"] == 1.0 for lv, t in zip(rob["latency"]["levels"],
             rob["latency"]["P-controller"], strict=True) if lv <= 2)
         and not docks_all("latency", 2)),
    ]


def test_the_claims_about_regenerated_records_hold():
    """Each listed claim is in its document and true of the records; after a reproduction,
    a failure here names the sentence to reword (and then this list)."""
    wrong = []
    for doc, phrase, holds in _claims():
        where = doc.relative_to(PROJECT_ROOT)
        if phrase not in _prose(doc):
            wrong.append(f"{where}: no longer says {phrase!r} (update the list in _claims)")
        elif not holds:
            wrong.append(f"{where}: says {phrase!r}, which the records no longer bear out")
    assert not wrong, "\n".join(wrong)


def record_value(file: str, path: str):
    """The value at `path` in the committed record `file` (see the module docstring)."""
    record = PROJECT_ROOT / file
    assert record.is_file(), f"marker names {file}, which is not in the repository"
    keys = path.split(".")
    if record.suffix == ".csv":
        with record.open(newline="") as f:
            rows = list(csv.DictReader(f))
        row, column = keys
        return float(rows[int(row)][column])
    node = json.loads(record.read_text())
    for i, key in enumerate(keys):
        if isinstance(node, list):
            node = node[int(key)]
        elif isinstance(node, dict) and key in node:
            node = node[key]
        else:
            have = sorted(node) if isinstance(node, dict) else type(node).__name__
            raise AssertionError(f"{file} has no {'.'.join(keys[: i + 1])!r}; there: {have}")
    return node


def render(value, fmt: str) -> str:
    *steps, spec = fmt.split(":")
    for step in steps:
        number = float(step[1:])
        if step[0] == "*":
            value *= number
        elif step[0] == "/":
            value /= number
        elif step[0] == "~":  # to this many significant figures
            value = float(f"{value:.{int(number)}g}")
        else:
            raise AssertionError(f"unknown step {step!r} in format {fmt!r}: use *N, /N or ~N")
    return format(value, spec)


def markers(path: Path):
    """(line number, quoted figure or None, marker match) for every record marker in `path`."""
    for n, line in enumerate(path.read_text().splitlines(), 1):
        start = 0
        for m in MARKER.finditer(line):
            segment = line[start:m.start()]
            start = m.end()
            figures = list(NUMBER.finditer(segment))
            last = figures[-1] if figures else None
            ok = last is not None and len(segment) - last.end() <= GAP
            yield n, (last.group() if ok else None), m


def test_every_marked_figure_is_its_record():
    checked, wrong = 0, []
    for doc in DOCS:
        for n, figure, m in markers(doc):
            where = f"{doc.relative_to(PROJECT_ROOT)}:{n}"
            if figure is None:
                wrong.append(f"{where}: no figure within {GAP} characters before {m.group()}")
                continue
            expected = render(record_value(m["file"], m["path"]), m["fmt"])
            checked += 1
            if figure != expected:
                wrong.append(f"{where}: says {figure}, {m['file']}#{m['path']} gives {expected}")
    assert not wrong, "figures that disagree with their records:\n" + "\n".join(wrong)
    assert checked >= 100, f"only {checked} marked figures found in README.md and docs/"


def unmarked_figures(markdown: str) -> list[str]:
    """The measured-looking figures of `markdown` outside code and the headline table's rows
    (checked by the tests above) that carry neither a record nor a source marker."""
    unmarked, in_code = [], False
    table_rows = tuple(f"| {w}{r}" for w in ("", "MuJoCo: ")
                       for r in ("Max Abs. Error", "Mean Abs. Error", "RMSE"))
    for n, line in enumerate(markdown.splitlines(), 1):
        if line.startswith("```"):
            in_code = not in_code
        if in_code or line.startswith(table_rows):
            continue
        text = re.sub(r"`[^`]*`|\]\([^)]*\)", lambda m: " " * len(m.group()), line)
        for phrase in NOT_FROM_A_RECORD:
            text = text.replace(phrase, " " * len(phrase))
        for figure in NUMBER.finditer(text):
            after = text[figure.end():]
            if "." not in figure.group() and not UNIT.match(after):
                continue
            if re.match(rf"[^\d<]{{0,{GAP}}}<!--\s*(record|source):", after) is None:
                unmarked.append(f"line {n}: {line[figure.start():figure.end() + 8]!r}")
    return unmarked


def test_the_readme_marks_the_figures_it_quotes():
    unmarked = unmarked_figures(README)
    assert not unmarked, ("README.md figures without a record or source marker (add "
                          "<!-- record: FILE#KEY FMT --> after each):\n" + "\n".join(unmarked))


def test_an_unmarked_figure_is_caught():
    text = ("trained in 325 s<!-- record: results/02_curriculum_training.json#training.wall_s"
            " .0f --> at 32.4 k/s, on Python 3.11\n`torch==2.13.0` and 5 Hz\n")
    assert unmarked_figures(text) == ["line 1: '32.4 k/s, on'"]


@pytest.mark.parametrize("fmt,value,text", [(".2f", 1.234, "1.23"), ("*100:.1f", 0.0195, "1.9"),
                                            ("/60:.1f", 653.5, "10.9"), ("d", 62, "62"),
                                            ("~3:,.0f", 118258.1, "118,000")])
def test_formats_render_as_documented(fmt, value, text):
    assert render(value, fmt) == text


def test_rewrite_puts_a_figure_back(tmp_path):
    doc = tmp_path / "x.md"
    doc.write_text("in 387 s<!-- record: results/02_curriculum_training.json#training.wall_s"
                   " .0f --> (10.5 M<!-- record: results/02_curriculum_training.json"
                   "#training.env_steps /1e6:.1f --> steps)\n")
    changes = rewrite(doc)
    record = "results/02_curriculum_training.json"
    wall = render(record_value(record, "training.wall_s"), ".0f")
    steps = render(record_value(record, "training.env_steps"), "/1e6:.1f")
    assert doc.read_text().startswith(f"in {wall} s<!--") and f"({steps} M<!--" in doc.read_text()
    assert changes == [f"x.md:1: {a} -> {b}" for a, b in (("387", wall), ("10.5", steps)) if a != b]
    assert rewrite(doc) == []


def test_a_wrong_figure_is_caught(tmp_path):
    doc = tmp_path / "x.md"
    doc.write_text("trained in 387 s<!-- record: results/02_curriculum_training.json"
                   "#training.wall_s .0f -->\n")
    (n, figure, m), = markers(doc)
    assert figure == "387"
    assert render(record_value(m["file"], m["path"]), m["fmt"]) != figure


def rewrite(doc: Path) -> list[str]:
    """Put each marked figure of `doc` back in line with its record (after a reproduction that
    changed the records); returns the changes, for a reader to check the prose around them."""
    changes, out = [], []
    for n, line in enumerate(doc.read_text().splitlines(keepends=True), 1):
        pieces, start = [], 0
        for m in MARKER.finditer(line):
            segment = line[start:m.start()]
            figures = list(NUMBER.finditer(segment))
            if figures and len(segment) - figures[-1].end() <= GAP:
                last = figures[-1]
                new = render(record_value(m["file"], m["path"]), m["fmt"])
                if new != last.group():
                    inside = doc.is_relative_to(PROJECT_ROOT)
                    name = doc.relative_to(PROJECT_ROOT) if inside else doc.name
                    changes.append(f"{name}:{n}: {last.group()} -> {new}")
                segment = segment[:last.start()] + new + segment[last.end():]
            pieces.append(segment + m.group())
            start = m.end()
        out.append("".join(pieces) + line[start:])
    doc.write_text("".join(out))
    return changes


if __name__ == "__main__":  # python tests/test_readme.py --rewrite: figures from the records
    import sys

    if sys.argv[1:] != ["--rewrite"]:
        sys.exit("usage: python tests/test_readme.py --rewrite  (rewrites the marked figures "
                 "of README.md and docs/*.md from their records and lists each change)")
    for doc in DOCS:
        for change in rewrite(doc):
            print(change)
