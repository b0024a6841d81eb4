"""The rows of Table I and beside it, in one table: what each row is, what it trains on, what an
ensemble is made of. The pipeline, the report and the experiments look rows up here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Row:
    key: str  # its name in paths and records (train/<key>/, eval/<key>/)
    label: str  # its name in tables and figures
    config: str | None = None  # configs/<config>.json it trains with; None: not trained here
    # What it trains on: the demonstrations ("demos"), DART's ("dart"), its DAgger chain's ("dagger").
    data: str = "demos"
    parts: tuple[str, str] | None = None  # an ensemble, assembled: its BC row and its k-NN row
    switch: str = "distance"  # an ensemble's rule between its parts (BCKnnEnsembleConfig.switch)
    own_bc_settings: bool = False  # an ensemble with its BC's settings, not configs/ensemble.json's
    single_agent: bool = False  # one agent whatever the training seeds: nothing random in what it is
    chunking: bool = False  # LeRobot's chunking policies: they train for Scale.chunk_steps
    extra: str | None = None  # the --extra_agents value that adds it beside Table I; None: in Table I
    paper: dict[str, float] | None = None  # Table I of Ke et al. (ICRA 2021): success (%), 25 real trials


# The paper's ensemble (Sec. II-C): BC+ObjC+Noise near the data, else k-NN+ObjC; the ensembles
# beside Table I swap in another BC and keep that k-NN.
ENSEMBLE_KNN = "knn_objc"

ROWS: dict[str, Row] = {
    row.key: row
    for row in (
        Row(
            "expert",
            "Expert",
            single_agent=True,
            paper={"cube": 100, "ball20": 80, "ball14": 68, "all": 82.7},
        ),
        Row(
            "replay",
            "Replay",
            single_agent=True,
            paper={"cube": 100, "ball20": 80, "ball14": 80, "all": 86.7},
        ),
        Row(
            "bc_robotc", "BC+RobotC", "bc_robotc", paper={"cube": 84, "ball20": 16, "ball14": 12, "all": 37.3}
        ),
        Row("bc_objc", "BC+ObjC", "bc_objc", paper={"cube": 92, "ball20": 16, "ball14": 24, "all": 44.0}),
        Row(
            "bc_objc_noise",
            "BC+ObjC+Noise",
            "bc_objc_noise",
            paper={"cube": 92, "ball20": 76, "ball14": 48, "all": 72.0},
        ),
        Row(
            "knn_robotc",
            "k-NN+RobotC",
            "knn_robotc",
            single_agent=True,
            paper={"cube": 64, "ball20": 28, "ball14": 8, "all": 33.3},
        ),
        Row(
            "knn_objc",
            "k-NN+ObjC",
            "knn_objc",
            single_agent=True,
            paper={"cube": 84, "ball20": 64, "ball14": 12, "all": 53.3},
        ),
        Row(
            "ensemble",
            "Ensemble",
            parts=("bc_objc_noise", ENSEMBLE_KNN),
            paper={"cube": 96, "ball20": 84, "ball14": 60, "all": 80.0},
        ),
        # Beside Table I (not the paper's): LeRobot's own policies, and BC+ObjC with the remedies
        # the paper could not run on hardware (DART's noisy demonstrations, DAgger's expert labels
        # on the agent's own states), each also as the BC of an ensemble.
        Row("act", "ACT", "act", chunking=True, extra="act"),
        Row("diffusion", "Diffusion Policy", "diffusion", chunking=True, extra="diffusion"),
        Row("bc_objc_dart", "BC+ObjC+DART", "bc_objc", data="dart", extra="dart"),
        Row(
            "ensemble_dart",
            "Ensemble, DART's BC",
            parts=("bc_objc_dart", ENSEMBLE_KNN),
            own_bc_settings=True,
            extra="dart",
        ),
        Row("bc_objc_dagger", "BC+ObjC+DAgger", "bc_objc", data="dagger", extra="dagger"),
        Row(
            "ensemble_dagger",
            "Ensemble, DAgger's BC",
            parts=("bc_objc_dagger", ENSEMBLE_KNN),
            own_bc_settings=True,
            extra="dagger",
        ),
        # The paper's ensemble with the switch chosen on validation (docs/BEYOND_THE_PAPER.md): the
        # k-NN until the robot stalls, then the BC.
        Row(
            "ensemble_stall",
            "Ensemble, stall switch",
            parts=("bc_objc_noise", ENSEMBLE_KNN),
            switch="stall",
            extra="stall",
        ),
    )
}
TABLE_I: tuple[Row, ...] = tuple(row for row in ROWS.values() if row.extra is None)
BESIDE: tuple[Row, ...] = tuple(row for row in ROWS.values() if row.extra is not None)
# ``--extra_agents`` values, in the order of their rows.
EXTRA_AGENTS: tuple[str, ...] = tuple(dict.fromkeys(row.extra for row in BESIDE))


def rows_of_run(extra_agents: list[str]) -> list[Row]:
    """The rows a run with ``--extra_agents=extra_agents`` evaluates: Table I's, then those beside."""
    return [*TABLE_I, *(row for row in BESIDE if row.extra in extra_agents)]
