"""The registry of rows: every row's config, data and parts are ones the pipeline can build."""

import json

from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR
from lerobot_chopsticks.reproduce.rows import BESIDE, ENSEMBLE_KNN, EXTRA_AGENTS, ROWS, TABLE_I, rows_of_run


def test_every_trained_row_has_a_config_and_every_ensemble_is_made_of_rows():
    for row in ROWS.values():
        if row.config:
            assert (CONFIGS_DIR / f"{row.config}.json").is_file(), row.key
        assert row.data in ("demos", "dart", "dagger"), row.key
        if row.parts:
            bc, knn = (ROWS[part] for part in row.parts)
            assert (
                row.config is None and knn.key == ENSEMBLE_KNN and bc.config and bc.extra in (None, row.extra)
            )
            policy = json.loads((CONFIGS_DIR / f"{knn.config}.json").read_text())["policy"]["type"]
            assert policy == "knn" and knn.single_agent and not bc.single_agent
    # Table I holds the paper's rows, each with its numbers; the rows beside have none.
    assert [row.key for row in TABLE_I][:2] == ["expert", "replay"] and len(TABLE_I) == 8
    assert all(row.paper and set(row.paper) == {"cube", "ball20", "ball14", "all"} for row in TABLE_I)
    assert all(row.paper is None for row in BESIDE)


def test_a_runs_rows_are_table_i_then_the_extra_agents_rows_in_registry_order():
    assert EXTRA_AGENTS == ("act", "diffusion", "dart", "dagger", "stall")
    assert rows_of_run([]) == list(TABLE_I)
    beside = [row.key for row in rows_of_run(["dagger", "act"])[len(TABLE_I) :]]
    assert beside == ["act", "bc_objc_dagger", "ensemble_dagger"]
