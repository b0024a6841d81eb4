"""Table I assembly and the grid maps of the reproduction report."""

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.report import (
    OBJECTS,
    PAPER_TABLE_I,
    ROWS,
    success_grid,
    table_markdown,
    table_rows,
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
