"""Table I with the paper's numbers beside ours, the 5 x 5 success heatmaps, and Fig. 4 (shift).

With more trials than the paper's 25, Table I is given twice: over the first pass of the grid
(the paper's protocol, 25 trials per object) and over every trial, with 95 % Wilson intervals;
the paper's claims are tested with one-sided Fisher exact tests on the trials pooled over objects.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lerobot_chopsticks import objects
from lerobot_chopsticks.layout import GRID, grid_cell
from lerobot_chopsticks.reproduce.shift import covariate_shift, pca_basis, relative_pose

OBJECTS: tuple[str, ...] = tuple(objects.OBJECTS)  # cube, ball20, ball14: the columns of Table I
# Rows of Table I: key, label. The trained agents' keys are the names of their configs/ files.
ROWS: tuple[tuple[str, str], ...] = (
    ("expert", "Expert"),
    ("replay", "Replay"),
    ("bc_robotc", "BC+RobotC"),
    ("bc_objc", "BC+ObjC"),
    ("bc_objc_noise", "BC+ObjC+Noise"),
    ("knn_robotc", "k-NN+RobotC"),
    ("knn_objc", "k-NN+ObjC"),
    ("ensemble", "Ensemble"),
)
AGENTS = tuple(key for key, _ in ROWS if key not in ("expert", "replay"))
# Rows beside Table I, not in it (not the paper's), trained and evaluated as its agents when asked
# for (``reproduce --extra_agents``): LeRobot's own policies, and BC+ObjC with the remedies the
# paper could not run on hardware (DART's noisy demonstrations, DAgger's expert labels on the
# agent's own states), each also as the BC of an ensemble with k-NN+ObjC.
EXTRA_ROWS: tuple[tuple[str, str], ...] = (
    ("act", "ACT"),
    ("diffusion", "Diffusion Policy"),
    ("bc_objc_dart", "BC+ObjC+DART"),
    ("ensemble_dart", "Ensemble, DART's BC"),
    ("bc_objc_dagger", "BC+ObjC+DAgger"),
    ("ensemble_dagger", "Ensemble, DAgger's BC"),
)
# ``--extra_agents`` values and the rows each adds.
EXTRA_AGENTS: dict[str, tuple[str, ...]] = {
    "act": ("act",),
    "diffusion": ("diffusion",),
    "dart": ("bc_objc_dart", "ensemble_dart"),
    "dagger": ("bc_objc_dagger", "ensemble_dagger"),
}
# Table I of Ke et al. (ICRA 2021): success (%) over 25 trials on the real robot.
PAPER_TABLE_I: dict[str, dict[str, float]] = {
    "expert": {"cube": 100, "ball20": 80, "ball14": 68, "all": 82.7},
    "replay": {"cube": 100, "ball20": 80, "ball14": 80, "all": 86.7},
    "bc_robotc": {"cube": 84, "ball20": 16, "ball14": 12, "all": 37.3},
    "bc_objc": {"cube": 92, "ball20": 16, "ball14": 24, "all": 44.0},
    "bc_objc_noise": {"cube": 92, "ball20": 76, "ball14": 48, "all": 72.0},
    "knn_robotc": {"cube": 64, "ball20": 28, "ball14": 8, "all": 33.3},
    "knn_objc": {"cube": 84, "ball20": 64, "ball14": 12, "all": 53.3},
    "ensemble": {"cube": 96, "ball20": 84, "ball14": 60, "all": 80.0},
}
PAPER_TRIALS = 25  # trials per object in the paper: one visit of each grid cell
# The paper's claims as (better, worse, claim), each tested on the trials pooled over objects.
CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("bc_objc", "bc_robotc", "the object frame helps BC"),
    ("bc_objc_noise", "bc_objc", "noise helps BC"),
    ("ensemble", "bc_objc_noise", "the ensemble beats its BC"),
    ("ensemble", "knn_objc", "the ensemble beats its k-NN"),
)
# Fig. 4's pairs: (agent, reference agent).
SHIFT_PAIRS: tuple[tuple[str, str], ...] = (
    ("knn_objc", "bc_objc"),
    ("bc_objc", "bc_objc_noise"),
    ("ensemble", "bc_objc_noise"),
)


def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate, in percent."""
    from scipy.stats import binomtest

    if n == 0:
        return (float("nan"), float("nan"))
    ci = binomtest(successes, n).proportion_ci(method="wilson")
    return (round(100 * ci.low, 1), round(100 * ci.high, 1))


def pooled(results: dict[str, dict[str, dict]], key: str, first: int | None = None) -> list[bool]:
    """Every trial of agent ``key`` (the first ``first`` of each object if given), objects pooled."""
    return [ok for obj in OBJECTS for ok in results[key][obj]["successes"][:first]]


def table_rows(
    results: dict[str, dict[str, dict]],
    first: int | None = None,
    rows_of=ROWS,
    labels: dict[str, dict[str, int]] | None = None,
) -> list[dict]:
    """One row per agent of ``rows_of``: our success per object and pooled (over the first
    ``first`` trials of each object if given), with 95 % intervals and trial counts, the paper's
    beside (None for a row the paper does not have) and, given ``labels``, the expert labels
    (frames) each row's agent trained on per object."""
    rows = []
    for key, label in rows_of:
        trials = {obj: results[key][obj]["successes"][:first] for obj in OBJECTS}
        trials["all"] = pooled(results, key, first)
        row = {
            "agent": key,
            "label": label,
            "sim": {c: 100.0 * float(np.mean(t)) for c, t in trials.items()},
            "ci95": {c: wilson(sum(t), len(t)) for c, t in trials.items()},
            "trials": {c: len(t) for c, t in trials.items()},
            "paper": PAPER_TABLE_I.get(key),
        }
        if labels is not None:
            row["labels"] = labels[key]
        rows.append(row)
    return rows


def claim_tests(results: dict[str, dict[str, dict]]) -> list[dict]:
    """Each of the paper's :data:`CLAIMS` on the pooled trials: counts and the one-sided Fisher p."""
    from scipy.stats import fisher_exact

    tests = []
    for better, worse, claim in CLAIMS:
        trials = {key: pooled(results, key) for key in (better, worse)}
        counts = {key: (sum(t), len(t)) for key, t in trials.items()}
        (k1, n1), (k2, n2) = counts[better], counts[worse]
        p = fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="greater").pvalue
        tests.append(
            {"claim": claim, "better": better, "worse": worse, "successes": counts, "p_one_sided": float(p)}
        )
    return tests


def table_markdown(rows: list[dict], intervals: bool = False) -> str:
    """The paper's layout (ours / paper, %; ours alone for rows the paper does not have); with
    ``intervals``, ours with its 95 % interval."""
    paper = " / paper" if rows[0]["paper"] else ""
    header = ["Method", *(f"{objects.OBJECTS[c].label} sim{paper}" for c in OBJECTS), f"All sim{paper}"]
    if "labels" in rows[0]:
        header.append("expert labels, " + " / ".join(OBJECTS))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = []
        for c in (*OBJECTS, "all"):
            ours = f"{row['sim'][c]:.1f}"
            if intervals:
                ours += " [{:.0f}, {:.0f}]".format(*row["ci95"][c])
            cells.append(f"{ours} / {row['paper'][c]:g}" if paper else ours)
        if "labels" in row:
            cells.append(" / ".join(f"{row['labels'][c]:,}".replace(",", " ") for c in OBJECTS))
        lines.append("| " + " | ".join([row["label"], *cells]) + " |")
    return "\n".join(lines) + "\n"


def claims_markdown(tests: list[dict]) -> str:
    labels = dict(ROWS)
    lines = ["| the paper's claim | ours, pooled over objects | one-sided Fisher p |", "|---|---|---|"]
    for t in tests:
        (k1, n1), (k2, n2) = t["successes"][t["better"]], t["successes"][t["worse"]]
        rates = f"{labels[t['better']]} {k1}/{n1} vs {labels[t['worse']]} {k2}/{n2}"
        lines.append(f"| {t['claim']} | {rates} | {t['p_one_sided']:.2g} |")
    return "\n".join(lines) + "\n"


def extra_rows(results: dict[str, dict[str, dict]]) -> tuple[tuple[str, str], ...]:
    """The rows of :data:`EXTRA_ROWS` that ``results`` has."""
    return tuple((key, label) for key, label in EXTRA_ROWS if key in results)


def write_table(
    results: dict[str, dict[str, dict]], out_dir: Path, labels: dict[str, dict[str, int]] | None = None
) -> str:
    """Write table_1.md and table_1.json (first pass, every trial, the claims, and the rows beside
    Table I if evaluated, with the expert ``labels`` each row's agent trained on); return the markdown."""
    extras = extra_rows(results)
    n = min(len(results[key][obj]["successes"]) for key, _ in (*ROWS, *extras) for obj in OBJECTS)

    def passes(title: str, rows_of, labels=None) -> tuple[dict, list[str]]:
        """The first pass and, with more trials, every trial: as JSON rows and as markdown."""
        first = table_rows(results, PAPER_TRIALS, rows_of, labels)
        json_rows = {"first_pass": first, "every_trial": None}
        parts = [title.format(first=min(n, PAPER_TRIALS)), table_markdown(first)]
        if n > PAPER_TRIALS:
            json_rows["every_trial"] = table_rows(results, rows_of=rows_of, labels=labels)
            parts += [
                f"\nEvery trial ({n} per object), with 95 % Wilson intervals:\n\n",
                table_markdown(json_rows["every_trial"], True),
            ]
        return json_rows, parts

    table, parts = passes(
        "Success (%), simulation / paper, the first {first} trials per object (the paper's protocol):\n\n",
        ROWS,
    )
    tests = claim_tests(results)
    parts += ["\nThe paper's claims, every trial pooled over the objects:\n\n", claims_markdown(tests)]
    beside = {}
    if extras:
        beside, beside_parts = passes(
            "\nBeside Table I (not in the paper), the same trials; each ensemble's k-NN is k-NN+ObjC on the "
            "demonstrations. Success (%), the first {first} trials per object:\n\n",
            extras,
            labels,
        )
        parts += beside_parts
    markdown = "".join(parts)
    (out_dir / "table_1.md").write_text(markdown)
    (out_dir / "table_1.json").write_text(
        json.dumps({**table, "claims": tests, "beside_table_1": beside}, indent=2)
    )
    return markdown


def success_grid(successes: list[bool], seeds: list[int]) -> np.ndarray:
    """Success rate per grid cell (``layout.grid_cell``: rows along x, away from the robot); NaN for unvisited cells."""
    size = GRID
    hits, visits = np.zeros((size, size)), np.zeros((size, size))
    for ok, seed in zip(successes, seeds, strict=True):
        row, col = grid_cell(seed)
        hits[row, col] += ok
        visits[row, col] += 1
    return np.divide(hits, visits, out=np.full((size, size), np.nan), where=visits > 0)


def plot_heatmaps(results: dict[str, dict[str, dict]], path: Path) -> None:
    """A 5 x 5 success map per agent (rows, LeRobot's policies last) and object (columns); the
    robot sits below each map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = (*ROWS, *extra_rows(results))
    fig, axes = plt.subplots(len(rows), len(OBJECTS), figsize=(2.2 * len(OBJECTS), 2.0 * len(rows)))
    for i, (key, label) in enumerate(rows):
        for j, obj in enumerate(OBJECTS):
            ax = axes[i, j]
            res = results[key][obj]
            if key == "replay":  # demonstrations were placed at random: no grid
                xy = np.asarray(res["object_xy"]).reshape(-1, 2)
                ax.scatter(xy[:, 1], xy[:, 0], c=res["successes"], cmap="RdYlGn", vmin=0, vmax=1, s=30)
                ax.set_xlim(0.1, -0.1)
                ax.set_ylim(0.4, 0.6)
            else:
                grid = success_grid(res["successes"], res["seeds"])
                ax.imshow(grid[:, ::-1], cmap="RdYlGn", vmin=0, vmax=1, origin="lower")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{label} · {obj} · {res['success_rate']:.0f}%", fontsize=7)
    fig.suptitle("Success per object placement (green = success; robot at the bottom)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def shift_table(states: dict[str, dict[str, np.ndarray]], demo_states: dict[str, np.ndarray]) -> dict:
    """Covariate shift (see :mod:`~lerobot_chopsticks.reproduce.shift`) of every agent and object."""
    return {
        key: {obj: covariate_shift(states[key][obj], demo_states[obj]) for obj in OBJECTS} for key in states
    }


def plot_shift(
    states: dict[str, dict[str, np.ndarray]], demo_states: dict[str, np.ndarray], shift: dict, path: Path
) -> None:
    """Fig. 4: rollout states of each pair against the demonstrations, after PCA (per object)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = dict(ROWS)
    fig, axes = plt.subplots(
        len(OBJECTS), len(SHIFT_PAIRS), figsize=(4.2 * len(SHIFT_PAIRS), 3.6 * len(OBJECTS))
    )
    rng = np.random.default_rng(0)
    for i, obj in enumerate(OBJECTS):
        demo = relative_pose(demo_states[obj])
        scale = demo.std(axis=0)
        scale[scale == 0] = 1.0
        mean, basis = pca_basis(demo / scale)

        def project(points: np.ndarray, mean=mean, basis=basis, scale=scale) -> np.ndarray:
            if len(points) > 4000:  # keep the figure light
                points = points[rng.choice(len(points), 4000, replace=False)]
            return (points / scale - mean) @ basis.T

        for j, (agent, reference) in enumerate(SHIFT_PAIRS):
            ax = axes[i, j]
            d = project(demo)
            ax.scatter(d[:, 0], d[:, 1], s=2, c="#7b3294", alpha=0.25, label="demonstrations")
            for key, color in ((reference, "#1a9641"), (agent, "#fdae61")):
                p = project(relative_pose(states[key][obj]))
                ax.scatter(
                    p[:, 0],
                    p[:, 1],
                    s=2,
                    c=color,
                    alpha=0.4,
                    label=f"{labels[key]} (shift {shift[key][obj]:.2f})",
                )
            ax.set_title(f"{obj}: {labels[agent]} vs {labels[reference]}", fontsize=9)
            ax.legend(fontsize=7, markerscale=4, loc="best")
            ax.set_xlabel("PC 1")
            ax.set_ylabel("PC 2")
    fig.suptitle("Rollout states vs demonstration states (object-centric pose, PCA of the demonstrations)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
