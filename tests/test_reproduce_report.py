"""Table I assembly and the grid maps of the reproduction report."""

import json

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.report import (
    OBJECTS,
    claim_tests,
    success_grid,
    table_markdown,
    table_rows,
    write_table,
)
from lerobot_chopsticks.reproduce.rows import ROWS, TABLE_I


def agents_with(rates: dict[str, list[float]], trials: int, default: float = 0.0) -> dict:
    """Every row of Table I: agent i of row ``key`` succeeds on every object in the first
    ``rates[key][i] * trials`` trials (one agent at ``default`` for rows not given)."""
    return {
        key: {
            obj: [
                {"training_seed": 1000 + i, "successes": [t < rate * trials for t in range(trials)]}
                for i, rate in enumerate(rates.get(key, [default]))
            ]
            for obj in OBJECTS
        }
        for key in (row.key for row in TABLE_I)
    }


def test_table_has_every_row_with_the_papers_numbers_beside():
    rows = table_rows(agents_with({"bc_objc": [0.75, 0.25]}, 4))
    assert [r["agent"] for r in rows] == [row.key for row in TABLE_I]
    assert rows[3]["mean"] == {"cube": 50.0, "ball20": 50.0, "ball14": 50.0, "all": 50.0}
    assert rows[3]["per_agent"]["all"] == [75.0, 25.0] and rows[3]["training_seeds"] == [1000, 1001]
    assert rows[3]["trials_per_agent"]["all"] == 12
    assert rows[7]["paper"] == ROWS["ensemble"].paper == {"cube": 96, "ball20": 84, "ball14": 60, "all": 80.0}
    markdown = table_markdown(rows)
    assert len(markdown.strip().splitlines()) == 2 + len(TABLE_I)
    assert (
        "| Ensemble | 0.0 [0, 0] / 96 | 0.0 [0, 0] / 84 | 0.0 [0, 0] / 60 | 0.0 [0, 0] / 80 | 0.0 | 1 x 4 |"
        in markdown
    )


def test_overall_is_over_every_agent_and_trial():
    records = agents_with({}, 4)
    records["expert"] = {
        obj: [{"successes": ok}]
        for obj, ok in zip(OBJECTS, ([True] * 4, [True, True, False, False], [False] * 4), strict=True)
    }
    assert table_rows(records)[0]["mean"]["all"] == pytest.approx(50.0)


def test_the_interval_holds_the_spread_between_agents():
    """Two rows of the same mean over 25 trials x 5 agents: the one whose agents disagree (0 or
    100 %) has the wider interval; one agent's interval is the trials' alone."""
    records = agents_with({}, 25)
    # Each agent succeeds on 15 of the 25 cells, a different 15 (the cells are alike).
    records["bc_objc"] = {
        obj: [{"successes": [(t + 5 * i) % 25 < 15 for t in range(25)]} for i in range(5)] for obj in OBJECTS
    }
    alike = table_rows(records)[3]["ci95"]["cube"]
    apart = table_rows(agents_with({"bc_objc": [1.0, 1.0, 1.0, 0.0, 0.0]}, 25))[3]["ci95"]["cube"]
    assert alike[0] <= 60 <= alike[1] and apart[0] <= 60 <= apart[1]
    assert apart[1] - apart[0] > 2 * (alike[1] - alike[0])


def test_success_grid_puts_seed_in_its_cell():
    grid = success_grid([True, False, True], [100_000, 100_001, 100_024])
    assert grid[0, 0] == 1.0 and grid[0, 1] == 0.0 and grid[4, 4] == 1.0
    assert np.isnan(grid).sum() == 22


def test_success_grid_averages_the_passes_over_a_cell():
    grid = success_grid([True, False, True, True], [100_000, 100_025, 100_050, 100_001])
    assert grid[0, 0] == pytest.approx(2 / 3) and grid[0, 1] == 1.0
    assert np.isnan(grid).sum() == 23


def test_claims_take_the_agent_as_the_unit_beside_fisher_on_the_pooled_trials():
    records = agents_with({"bc_objc_noise": [0.9, 0.8, 1.0], "bc_objc": [0.1, 0.2, 0.0]}, 25)
    tests = {t["claim"]: t for t in claim_tests(records)}
    noise = tests["noise helps BC"]
    assert noise["successes"]["bc_objc_noise"] == (3 * 68, 225) and noise["agents"]["bc_objc"] == 3
    assert noise["probability_of_improvement"]["probability"] == 1.0 and noise["holds"]
    assert noise["p_one_sided"] < 1e-50
    # The ensemble (0 %) is not better than its BC (90 %).
    ensemble = tests["the ensemble beats its BC"]
    assert ensemble["probability_of_improvement"]["probability"] == 0.0 and not ensemble["holds"]
    assert ensemble["p_one_sided"] > 0.99
    # One lucky agent of three is no effect with the agent as the unit, though the trials say so.
    lucky = agents_with({"bc_objc": [1.0, 0.0, 0.0], "bc_robotc": [0.2, 0.2, 0.2]}, 25)
    frame = {t["claim"]: t for t in claim_tests(lucky)}["the object frame helps BC"]
    assert not frame["holds"] and frame["p_one_sided"] < 0.05


def test_table_and_claims_are_written_as_markdown_and_json(tmp_path):
    markdown = write_table(agents_with({"expert": [0.25]}, 100), tmp_path)
    assert "| Expert | 25.0 [" in markdown and "| 1 x 100 |" in markdown and "noise helps BC" in markdown
    saved = json.loads((tmp_path / "table_1.json").read_text())
    assert saved["table_1"][0]["trials_per_agent"]["all"] == 300 and len(saved["claims"]) == 4
    assert saved["beside_table_1"] == []


def test_rows_beside_table_1_get_a_table_of_their_own_with_their_labels_and_no_paper(tmp_path):
    records = agents_with({"expert": [1.0]}, 25)
    records["act"] = {obj: [{"successes": [t < 10 for t in range(25)]}] * 2 for obj in OBJECTS}
    labels = {"act": {"cube": 1200, "ball20": 900, "ball14": 1000}}
    table_1, beside = write_table(records, tmp_path, labels).split("Beside Table I (not in the paper)")
    assert "ACT" not in table_1 and "Diffusion" not in beside and "expert labels" not in table_1
    header = (
        "| Method | Cube sim | Ball ⌀20 mm sim | Ball ⌀14 mm sim | All sim | IQM, all | agents x trials "
        "| expert labels, cube / ball20 / ball14 |"
    )
    assert header in beside
    assert "| ACT | 40.0 [" in beside and "| 40.0 | 2 x 25 | 1 200 / 900 / 1 000 |" in beside
    saved = json.loads((tmp_path / "table_1.json").read_text())
    assert [r["agent"] for r in saved["table_1"]] == [row.key for row in TABLE_I]
    assert [r["agent"] for r in saved["beside_table_1"]] == ["act"]
    assert (
        saved["beside_table_1"][0]["paper"] is None and saved["beside_table_1"][0]["labels"] == labels["act"]
    )
