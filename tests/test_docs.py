"""The documentation: one copy of each subject, measured tables rendered from their data files,
the generated reference pages, the README's size. (`mkdocs build --strict` runs in .ci/run;
tests/test_readme.py runs every page's commands and code blocks.)"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT

from pdtorch import measured

DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
DATA = sorted((DOCS / "data").glob("*.json"))


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "scripts/docs_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_is_short_and_has_no_history():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    # a commit hash (7+ hex digits with a letter and a digit) or a dated measurement
    hashes = [h for h in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"\d", h)]
    assert not [h for h in hashes if re.search(r"[a-f]", h)], hashes
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text)


def test_the_pipeline_diagram_is_drawn_once():
    """One copy (docs/running.md); the README and the Snakefile point to it."""
    drawn = re.compile(r"sample\s*─►\s*viterate|sample\s*->\s*viterate|sample \(per system\) ->")
    sources = [*PAGES, ROOT / "Snakefile", *sorted((ROOT / "workflow/rules").glob("*.smk"))]
    copies = [p.relative_to(ROOT) for p in sources if drawn.search(p.read_text())]
    assert copies == [Path("docs/running.md")], copies


def test_the_metric_definitions_are_written_once():
    """The definitions live in pdtorch.evaluation's docstring, which docs/reference/metrics.md
    renders; no page writes a second copy."""
    definition = re.compile(r"⌈T/4⌉|ceil\(T/4\)|\(1/T\) Σ|\(1/T\) sum|Σ_k γ\^k r_k|sum_k gamma\^k")
    copies = [p.relative_to(ROOT) for p in PAGES if definition.search(p.read_text())]
    assert copies == [], copies
    import pdtorch.evaluation

    assert definition.search(pdtorch.evaluation.__doc__)
    assert "::: pdtorch.evaluation" in (DOCS / "reference/metrics.md").read_text()


def _documented_columns(section: str) -> list[str]:
    text = (DOCS / "reference/tables.md").read_text()
    body = text.split(f"## {section}", 1)[1].split("\n## ", 1)[0]
    columns = []
    for line in body.splitlines():
        if line.startswith("| `"):
            columns += re.findall(r"`([^`<]+)`", line.split("|")[1])
    return columns


@pytest.mark.parametrize(
    ("section", "module", "name"),
    [
        ("Episode tables", "pdtorch.evaluation", "TABLE_COLUMNS"),
        ("`summary.csv`", "pdtorch.stats", "SUMMARY_COLUMNS"),
        ("`tests.csv`", "pdtorch.stats", "TEST_COLUMNS"),
        ("`gym_eval.csv`", "pdtorch.gym.evaluate", "GYM_EVAL_COLUMNS"),
        ("`<system>/reference.csv`", "pdtorch.reference", "TABLE_COLUMNS"),
        ("`regret.csv`", "pdtorch.regret", "EPISODE_COLUMNS"),
    ],
)
def test_the_tables_page_lists_every_column_of_the_code(section, module, name):
    columns = getattr(importlib.import_module(module), name)
    documented = _documented_columns(section)
    if name == "GYM_EVAL_COLUMNS":  # that section documents both Gymnasium tables
        from pdtorch.gym.evaluate import EPISODE_COLUMNS

        columns = [*columns, *EPISODE_COLUMNS]
    if module == "pdtorch.regret":  # and that one both regret tables
        from pdtorch.regret import SUMMARY_COLUMNS

        columns = [*columns, *SUMMARY_COLUMNS]
    assert sorted(set(documented)) == sorted(set(columns))


def test_generated_reference_covers_every_command_key_and_system():
    from pdtorch import cli, systems

    hooks = _hooks()
    text = hooks.generate("<!-- generated: cli -->")
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for command in sub.choices:
        assert f"### `pdtorch {command} --help`" in text
    config = hooks.generate("<!-- generated: config -->")
    for key in ("run", "seed", "systems.<name>.grid[].count", "methods.<name>", "stats.resamples"):
        assert f"| `{key}` |" in config, key
    described = hooks.generate("<!-- generated: systems -->")
    for name in systems.names():
        assert f"## `{name}`" in described
    assert "| `dt` | `0.05` | s |" in described  # the pendulum's time step and its unit
    with pytest.raises(ValueError, match="unknown generated block 'nope'"):
        hooks.generate("<!-- generated: nope -->")


def test_every_generated_marker_names_a_generator():
    hooks = _hooks()
    for page in PAGES:
        for name in hooks.GENERATED.findall(page.read_text()):
            assert name in hooks.GENERATORS, (page, name)


# -------------------------------------------------------------------- measured tables


def test_the_measured_tables_are_rendered_from_their_data_files():
    stale = measured.render_tree(DOCS, check=True)
    assert not stale, f"re-render with: python -m pdtorch.measured docs ({stale})"


def test_every_data_file_names_its_machine_load_date_and_code():
    assert DATA, "no measured data files under docs/data"
    used = {p for page in PAGES for p in measured.marked_paths(page.read_text())}
    for path in DATA:
        data = measured.read(path)
        assert data["machine"]["cpu"] and data["machine"]["cores"] >= 1
        assert len(data["load"]["before"]) == 3 and len(data["load"]["after"]) == 3
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", data["date"])
        assert data["code"]["commit"] and data["code"]["dirty"] in (True, False)
        assert data["command"].startswith(("python ", "nice python ", "pdtorch "))
        assert f"data/{path.name}" in used, f"{path} is rendered on no page"


# decimals, times, memory, ratios (2.05×, not the grid product 50 × 51), percentages, clock times
NUMBER = re.compile(r"\d+\.\d+|\d+\s?(?:s|ms|min|µs|GiB|GB|MB|%)(?!\w)|\d+×|\d+:\d\d")


def _unmarked_tables(text: str) -> list[str]:
    """The table rows of a page outside measured-table markers and code blocks."""
    text = measured.MARKER.sub("", text)
    text = re.sub(r"^[ \t]*```.*?^[ \t]*```", "", text, flags=re.S | re.M)
    return [line for line in text.splitlines() if line.lstrip().startswith("|")]


def test_no_table_carries_a_measured_number_outside_a_data_file():
    """A number with a decimal point, a unit of time, memory or ratio, or a clock time in a
    table row outside the markers must be one a data file holds (as the page shows it)."""
    known = {cell for path in DATA for row in measured.cells(measured.read(path)) for cell in row}
    allowed = {
        # sizes and constants, not measurements
        "4.4", "0.01", "0.05", "0.5", "0.6", "1.0", "1.5", "2.5",
    }  # fmt: skip
    bad = []
    for page in PAGES:
        for row in _unmarked_tables(page.read_text()):
            for number in NUMBER.findall(row):
                if number not in allowed and not any(number in cell for cell in known):
                    bad.append((page.relative_to(ROOT).as_posix(), number, row.strip()[:80]))
    assert not bad, bad


def test_the_rule_catches_a_hand_typed_number():
    assert NUMBER.findall("| mpi-csr | 8.8 s [5.5–12.2] | 2.05× | 25 |")
    assert _unmarked_tables("| a | 1.25 s |\n") and not _unmarked_tables(
        "<!-- table: data/x.json -->\n| a | 1.25 s |\n<!-- end table -->"
    )


def test_render_write_read_round_trip(tmp_path):
    path = measured.write(
        tmp_path / "data" / "x.json",
        title="t",
        command="python benchmarks/x.py",
        columns=["case", "time s"],
        rows=[["a", 1.23456], ["b|c", None]],
        load_before=[0.5, 0.4, 0.3],
        formats={"time s": ".2f"},
    )
    data = json.loads(path.read_text())
    assert data["machine"]["cores"] >= 1 and data["load"]["before"] == [0.5, 0.4, 0.3]
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- table: data/x.json -->\nstale\n<!-- end table -->\nend\n")
    assert measured.render_tree(tmp_path, check=True) == [page]
    assert measured.render_tree(tmp_path) == [page]
    text = page.read_text()
    assert "| a | 1.23 |" in text and "| b\\|c | — |" in text and "stale" not in text
    assert text.startswith("intro\n") and text.endswith("<!-- end table -->\nend\n")
    assert measured.render_tree(tmp_path, check=True) == []  # idempotent
    # inside a list item: the table takes the markers' indent
    page.write_text("- item\n\n  <!-- table: data/x.json -->\n  <!-- end table -->\n")
    measured.render_tree(tmp_path)
    assert "\n  | a | 1.23 |\n" in page.read_text()
    assert measured.render_tree(tmp_path, check=True) == []


def test_bad_data_files_are_one_line(tmp_path):
    with pytest.raises(measured.InputError, match="does not exist"):
        measured.read(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(measured.InputError, match="is not JSON"):
        measured.read(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(measured.InputError, match="not a pdtorch.measured/1 file"):
        measured.read(tmp_path / "other.json")
    with pytest.raises(ValueError, match="has 1 cells for 2 columns"):
        measured.write(
            tmp_path / "x.json", title="t", command="c", columns=["a", "b"], rows=[[1]],
            load_before=[0, 0, 0],
        )  # fmt: skip


# -------------------------------------------------------------------- figures

IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")
FIGURE_BYTES = 150_000  # down-sized copies of the report's figures (benchmarks/study_docs.py)


def test_every_study_figure_is_embedded_small_and_named_by_its_data_file():
    figures = sorted((DOCS / "studies" / "figures").glob("*.png"))
    embedded = {
        (page.parent / m).resolve()
        for page in DOCS.rglob("*.md")
        for m in IMAGE.findall(page.read_text())
    }
    missing = [p for p in embedded if not p.is_file()]
    assert not missing, f"pages embed figures that do not exist: {missing}"
    notes = " ".join(measured.read(path).get("notes", "") for path in DATA)
    for figure in figures:
        assert figure.resolve() in embedded, f"{figure} is embedded on no page"
        assert figure.stat().st_size <= FIGURE_BYTES, f"{figure}: {figure.stat().st_size} bytes"
        rel = figure.relative_to(DOCS).as_posix()
        assert rel in notes, f"{figure}: no data file says which run made it"


def test_a_data_file_does_not_make_the_code_dirty(tmp_path):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "docs" / "data").mkdir(parents=True)
    (tmp_path / "docs" / "data" / "x.json").write_text("{}\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    (tmp_path / "docs" / "data" / "x.json").write_text('{"a": 1}\n')
    assert measured.code_version(tmp_path)["dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    assert measured.code_version(tmp_path)["dirty"] is True


def test_a_pipe_in_a_column_name_does_not_split_the_table(tmp_path):
    path = measured.write(
        tmp_path / "x.json",
        title="t",
        command="python benchmarks/x.py",
        columns=["regret % of |J|", "n"],
        rows=[[1.5, 2]],
        load_before=[0.1, 0.1, 0.1],
    )
    header, rule, row = measured.table(measured.read(path)).splitlines()[:3]
    assert header == "| regret % of \\|J\\| | n |" and rule == "|---|---|"
    assert row == "| 1.5 | 2 |"
