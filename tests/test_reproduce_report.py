"""Table I assembly and the grid maps of the reproduction report."""

import json

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.report import (
    OBJECTS,
    PAPER_TABLE_I,
    ROWS,
    claim_tests,
    success_grid,
    table_markdown,
    table_rows,
    write_table,
)


def fake_results():
    # Row i succeeds in the first i trials of 4 on every object.
    return {
        key: {obj: {"success_rate": 25.0 * i, "successes": [t < i for t in range(4)]} for obj in OBJECTS}
        for i, (key, _) in enumerate(ROWS)
        if i <= 4
    } | {
        key: {obj: {"success_rate": 0.0, "successes": [False] * 4} for obj in OBJECTS} for key, _ in ROWS[5:]
    }


def test_table_has_every_row_with_the_papers_numbers_beside():
    rows = table_rows(fake_results())
    assert [r["agent"] for r in rows] == [key for key, _ in ROWS]
    assert rows[3]["sim"] == {"cube": 75.0, "ball20": 75.0, "ball14": 75.0, "all": 75.0}
    assert (
        rows[7]["paper"] == PAPER_TABLE_I["ensemble"] == {"cube": 96, "ball20": 84, "ball14": 60, "all": 80.0}
    )
    markdown = table_markdown(rows)
    assert len(markdown.strip().splitlines()) == 2 + len(ROWS)
    assert "| Ensemble | 0.0 / 96 | 0.0 / 84 | 0.0 / 60 | 0.0 / 80 |" in markdown


def test_overall_is_over_all_trials():
    results = fake_results()
    results["expert"]["cube"] = {"success_rate": 100.0, "successes": [True] * 4}
    results["expert"]["ball20"] = {"success_rate": 50.0, "successes": [True, True, False, False]}
    results["expert"]["ball14"] = {"success_rate": 0.0, "successes": [False] * 4}
    assert table_rows(results)[0]["sim"]["all"] == pytest.approx(50.0)


def test_success_grid_puts_seed_in_its_cell():
    grid = success_grid([True, False, True], [100_000, 100_001, 100_024])
    assert grid[0, 0] == 1.0 and grid[0, 1] == 0.0 and grid[4, 4] == 1.0
    assert np.isnan(grid).sum() == 22


def test_success_grid_averages_the_passes_over_a_cell():
    grid = success_grid([True, False, True, True], [100_000, 100_025, 100_050, 100_001])
    assert grid[0, 0] == pytest.approx(2 / 3) and grid[0, 1] == 1.0
    assert np.isnan(grid).sum() == 23


def results_with(rates: dict[str, float], trials: int) -> dict:
    """Every object of agent ``key`` succeeds in the first ``rates[key] * trials`` trials."""
    return {
        key: {
            obj: {"successes": [t < rates.get(key, 0.0) * trials for t in range(trials)]} for obj in OBJECTS
        }
        for key, _ in ROWS
    }


def test_claims_are_one_sided_fisher_tests_on_the_pooled_trials():
    tests = {t["claim"]: t for t in claim_tests(results_with({"bc_objc_noise": 0.9, "bc_objc": 0.1}, 100))}
    noise = tests["noise helps BC"]
    assert noise["successes"]["bc_objc_noise"] == (270, 300) and noise["successes"]["bc_objc"] == (30, 300)
    assert noise["p_one_sided"] < 1e-50
    # The ensemble (0 %) is not better than its BC (90 %): the one-sided p is ~1.
    assert tests["the ensemble beats its BC"]["p_one_sided"] > 0.99


def test_table_gives_the_first_pass_and_every_trial_with_intervals(tmp_path):
    # Expert: every trial of the first pass succeeds, none after: 25 % over 100 trials.
    markdown = write_table(results_with({"expert": 0.25}, 100), tmp_path)
    first_pass, every = markdown.split("Every trial (100 per object)")
    assert "| Expert | 100.0 / 100 |" in first_pass
    assert "| Expert | 25.0 [18, 34] / 100 |" in every
    saved = json.loads((tmp_path / "table_1.json").read_text())
    assert saved["first_pass"][0]["trials"]["all"] == 75 and saved["every_trial"][0]["trials"]["all"] == 300
    assert len(saved["claims"]) == 4


def test_table_of_one_pass_has_no_second_table(tmp_path):
    markdown = write_table(results_with({"expert": 1.0}, 25), tmp_path)
    assert "Every trial" not in markdown and "noise helps BC" in markdown
    assert json.loads((tmp_path / "table_1.json").read_text())["every_trial"] is None


def test_rows_beside_table_1_get_a_table_of_their_own_with_their_labels_and_no_paper(tmp_path):
    results = results_with({"expert": 1.0}, 100)
    results["act"] = {obj: {"successes": [t < 50 for t in range(100)]} for obj in OBJECTS}
    labels = {"act": {"cube": 1200, "ball20": 900, "ball14": 1000}}
    table_1, beside = write_table(results, tmp_path, labels).split("Beside Table I (not in the paper)")
    assert "ACT" not in table_1 and "Diffusion" not in beside and "expert labels" not in table_1
    header = "| Method | Cube sim | Ball ⌀20 mm sim | Ball ⌀14 mm sim | All sim | expert labels, cube / ball20 / ball14 |"
    assert header in beside
    assert "| ACT | 100.0 | 100.0 | 100.0 | 100.0 | 1 200 / 900 / 1 000 |" in beside  # the first 25 trials
    assert (
        "| ACT | 50.0 [40, 60] | 50.0 [40, 60] | 50.0 [40, 60] | 50.0 [44, 56] | 1 200 / 900 / 1 000 |"
        in beside
    )
    saved = json.loads((tmp_path / "table_1.json").read_text())
    assert [r["agent"] for r in saved["first_pass"]] == [key for key, _ in ROWS]
    assert [r["agent"] for r in saved["beside_table_1"]["first_pass"]] == ["act"]
    assert saved["beside_table_1"]["every_trial"][0]["paper"] is None
    assert saved["beside_table_1"]["every_trial"][0]["labels"] == labels["act"]
