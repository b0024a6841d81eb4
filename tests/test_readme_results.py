"""The README's headline result is generated from the committed run's JSON, not typed
(scripts/readme_results.py); these tests fail when the two disagree. No simulation."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "readme_results.py"


def _script():
    spec = importlib.util.spec_from_file_location("readme_results", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_results_block_is_current(capsys):
    """`scripts/readme_results.py --check` passes on the committed README and table_1.json."""
    rc = _script().main(["--check"])
    assert rc == 0, capsys.readouterr().err


def test_block_carries_the_runs_numbers_and_table_1_md():
    """The block is the report's own Table I (as in the run's table_1.md) and names the figure."""
    script = _script()
    table = json.loads(script.TABLE.read_text())
    generated = script.block(table)
    table_md = (script.TABLE.parent / "table_1.md").read_text()
    # table_1.md's Table I (the lines between its header and the claims) appears verbatim.
    first = table_md.splitlines()
    rows = first[first.index(next(line for line in first if line.startswith("| Method"))) :]
    rows = rows[: next(i for i, line in enumerate(rows) if not line.startswith("|"))]
    assert "\n".join(rows) in generated
    assert script.FIGURE in generated and (ROOT / script.FIGURE).is_file()
    head = next(row for row in table["table_1"] if row["agent"] == script.HEADLINE_ROW)
    assert f"{head['mean']['all']:.1f} %" in generated


def test_check_fails_when_the_readme_is_stale(tmp_path, capsys):
    """A changed number in the JSON, or a README without the markers, makes --check exit 1."""
    script = _script()
    table = json.loads(script.TABLE.read_text())
    table["table_1"][0]["mean"]["all"] = 12.3
    stale = tmp_path / "table_1.json"
    stale.write_text(json.dumps(table))
    assert script.main(["--check", "--table", str(stale)]) == 1
    assert "out of date" in capsys.readouterr().err

    readme = tmp_path / "README.md"
    readme.write_text("# no block here\n")
    assert script.main(["--check", "--readme", str(readme)]) == 1
    assert "no results block" in capsys.readouterr().err
    # Writing fills a README's (empty) block in place, and the check then passes.
    readme.write_text(f"# x\n\n{script.START}\n{script.END}\n\nafter\n")
    assert script.main(["--readme", str(readme)]) == 0
    assert script.main(["--check", "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# x\n\n") and text.endswith("\n\nafter\n")
