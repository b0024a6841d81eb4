"""Table I with the paper's numbers beside ours, the 5 x 5 success heatmaps, and Fig. 4 (shift).

A row of Table I is several agents (training seeds), each evaluated on the same grid trials; its
success is the mean over agents and trials with a two-level bootstrap interval over both
(:mod:`.seed_stats`). The paper's claims are tested with the agent as the unit (rliable's
probability of improvement), beside one-sided Fisher exact tests on the trials pooled.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lerobot_chopsticks import objects
from lerobot_chopsticks.layout import GRID, grid_cell
from lerobot_chopsticks.reproduce.rows import BESIDE, ROWS, TABLE_I, Row
from lerobot_chopsticks.reproduce.seed_stats import outcomes, probability_of_improvement, summarise
from lerobot_chopsticks.reproduce.shift import ShiftReference, pca_basis, relative_pose

OBJECTS: tuple[str, ...] = tuple(objects.OBJECTS)  # cube, ball20, ball14: the columns of Table I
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


def matrices(records: dict[str, dict[str, list[dict]]], key: str) -> dict[str, np.ndarray]:
    """Row ``key``'s (agents x trials) 0/1 outcomes per object (:func:`.seed_stats.outcomes`)."""
    return {obj: outcomes(records[key][obj]) for obj in OBJECTS}


def table_rows(
    records: dict[str, dict[str, list[dict]]],
    rows_of: tuple[Row, ...] = TABLE_I,
    labels: dict[str, dict[str, int]] | None = None,
) -> list[dict]:
    """One row per row of ``rows_of``: our success per object and pooled over the agents
    (training seeds) and their trials (:func:`.seed_stats.summarise`: mean, 95 % interval, IQM,
    each agent's rate), the paper's beside (None for a row the paper does not have) and, given ``labels``, the
    expert labels (frames) each row's agents trained on per object (mean over the agents)."""
    rows = []
    for row_of in rows_of:
        key = row_of.key
        per_object = matrices(records, key)
        stats = {obj: summarise([m]) for obj, m in per_object.items()}
        stats["all"] = summarise(list(per_object.values()))
        row = {
            "agent": key,
            "label": row_of.label,
            "training_seeds": [r.get("training_seed") for r in records[key][OBJECTS[0]]],
            **{
                field: {c: s[field] for c, s in stats.items()}
                for field in ("mean", "ci95", "iqm", "per_agent")
            },
            "trials_per_agent": {c: s["trials_per_agent"] for c, s in stats.items()},
            "paper": row_of.paper,
        }
        if labels is not None:
            row["labels"] = labels[key]
        rows.append(row)
    return rows


def claim_tests(records: dict[str, dict[str, list[dict]]]) -> list[dict]:
    """Each of the paper's :data:`CLAIMS` with the agent (training seed) as the unit: rliable's
    probability of improvement over the per-object rates, with its interval (the claim holds when
    the interval is above 0.5); beside it the one-sided Fisher test on every trial pooled."""
    from scipy.stats import fisher_exact

    tests = []
    for better, worse, claim in CLAIMS:
        x, y = matrices(records, better), matrices(records, worse)
        counts = {
            key: (int(sum(m.sum() for m in mats.values())), int(sum(m.size for m in mats.values())))
            for key, mats in ((better, x), (worse, y))
        }
        (k1, n1), (k2, n2) = counts[better], counts[worse]
        improvement = probability_of_improvement(x, y)
        tests.append(
            {
                "claim": claim,
                "better": better,
                "worse": worse,
                "agents": {better: len(records[better][OBJECTS[0]]), worse: len(records[worse][OBJECTS[0]])},
                "successes": counts,
                "probability_of_improvement": improvement,
                "holds": improvement["ci95"][0] > 0.5,
                "p_one_sided": float(
                    fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="greater").pvalue
                ),
            }
        )
    return tests


def table_markdown(rows: list[dict]) -> str:
    """The paper's layout, ours as the mean over agents and trials with its 95 % interval (/ the
    paper's, for its rows), the IQM of the agents' rates and the agents x trials per object."""
    paper = " / paper" if rows[0]["paper"] else ""
    header = ["Method", *(f"{objects.OBJECTS[c].label} sim{paper}" for c in OBJECTS), f"All sim{paper}"]
    header += ["IQM, all", "agents x trials"]
    if "labels" in rows[0]:
        header.append("expert labels, " + " / ".join(OBJECTS))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = []
        for c in (*OBJECTS, "all"):
            ours = "{:.1f} [{:.0f}, {:.0f}]".format(row["mean"][c], *row["ci95"][c])
            cells.append(f"{ours} / {row['paper'][c]:g}" if paper else ours)
        cells += [
            f"{row['iqm']['all']:.1f}",
            f"{len(row['per_agent']['all'])} x {row['trials_per_agent']['cube']}",
        ]
        if "labels" in row:
            cells.append(" / ".join(f"{row['labels'][c]:,}".replace(",", " ") for c in OBJECTS))
        lines.append("| " + " | ".join([row["label"], *cells]) + " |")
    return "\n".join(lines) + "\n"


def claims_markdown(tests: list[dict]) -> str:
    lines = [
        "| the paper's claim | agents a side | ours, every trial pooled | P(better > worse) [95 %], agent as unit "
        "| holds | one-sided Fisher p, trials |",
        "|---|---|---|---|---|---|",
    ]
    for t in tests:
        (k1, n1), (k2, n2) = t["successes"][t["better"]], t["successes"][t["worse"]]
        rates = f"{ROWS[t['better']].label} {k1}/{n1} vs {ROWS[t['worse']].label} {k2}/{n2}"
        poi = t["probability_of_improvement"]
        agents = f"{t['agents'][t['better']]} vs {t['agents'][t['worse']]}"
        interval = "{:.2f} [{:.2f}, {:.2f}]".format(poi["probability"], *poi["ci95"])
        holds = "yes" if t["holds"] else "no"
        lines.append(f"| {t['claim']} | {agents} | {rates} | {interval} | {holds} | {t['p_one_sided']:.2g} |")
    return "\n".join(lines) + "\n"


def extra_rows(records: dict) -> tuple[Row, ...]:
    """The rows beside Table I that ``records`` has."""
    return tuple(row for row in BESIDE if row.key in records)


def write_table(
    records: dict[str, dict[str, list[dict]]], out_dir: Path, labels: dict[str, dict[str, int]] | None = None
) -> str:
    """Write table_1.md and table_1.json (Table I over the agents and their trials, the claims,
    and the rows beside Table I if evaluated, with the expert ``labels`` each row's agents trained
    on); return the markdown. ``records``: row -> object -> one evaluation record per agent."""
    table = table_rows(records)
    tests = claim_tests(records)
    parts = [
        "Success (%), simulation / paper: the mean over every agent (training seed) of a row and its "
        "grid trials, with a 95 % bootstrap interval over both (agents resampled, then trials); the "
        "IQM of the agents' success rates beside:\n\n",
        table_markdown(table),
        "\nThe paper's claims, the agent as the unit (rliable's probability of improvement over the "
        "per-object success rates, averaged over the objects; it holds when its interval is above "
        "0.5), beside the trial-level test:\n\n",
        claims_markdown(tests),
    ]
    beside = []
    if extras := extra_rows(records):
        beside = table_rows(records, extras, labels)
        parts += [
            "\nBeside Table I (not in the paper), the same trials; each ensemble's k-NN is k-NN+ObjC on "
            "the demonstrations. Success (%):\n\n",
            table_markdown(beside),
        ]
    markdown = "".join(parts)
    (out_dir / "table_1.md").write_text(markdown)
    (out_dir / "table_1.json").write_text(
        json.dumps({"table_1": table, "claims": tests, "beside_table_1": beside}, indent=2)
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


def plot_heatmaps(records: dict[str, dict[str, list[dict]]], path: Path) -> None:
    """A 5 x 5 success map per row (rows, LeRobot's policies last) and object (columns), over every
    agent's trials (the robot sits below each map), and a strip of each agent's success per object."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = (*TABLE_I, *extra_rows(records))
    fig, axes = plt.subplots(len(rows), len(OBJECTS) + 1, figsize=(2.2 * (len(OBJECTS) + 1), 2.0 * len(rows)))
    for i, row in enumerate(rows):
        key, label = row.key, row.label
        for j, obj in enumerate(OBJECTS):
            ax = axes[i, j]
            agents = records[key][obj]
            successes = [ok for r in agents for ok in r["successes"]]
            if key == "replay":  # demonstrations were placed at random: no grid
                xy = np.asarray([p for r in agents for p in r["object_xy"]]).reshape(-1, 2)
                ax.scatter(xy[:, 1], xy[:, 0], c=successes, cmap="RdYlGn", vmin=0, vmax=1, s=30)
                ax.set_xlim(0.1, -0.1)
                ax.set_ylim(0.4, 0.6)
            else:
                grid = success_grid(successes, [seed for r in agents for seed in r["seeds"]])
                ax.imshow(grid[:, ::-1], cmap="RdYlGn", vmin=0, vmax=1, origin="lower")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{label} · {obj} · {100 * np.mean(successes):.0f}%", fontsize=7)
        strip = axes[i, -1]
        for j, obj in enumerate(OBJECTS):
            rates = [100 * np.mean(r["successes"]) for r in records[key][obj]]
            strip.scatter(np.full(len(rates), j) + np.linspace(-0.15, 0.15, len(rates)), rates, s=12)
        strip.set_xticks(range(len(OBJECTS)), OBJECTS, fontsize=6)
        strip.set_ylim(-5, 105)
        strip.tick_params(labelsize=6)
        strip.set_title(f"{label} · each agent (%)", fontsize=7)
    fig.suptitle(
        "Success per object placement over every agent (green = success; robot at the bottom)", fontsize=9
    )
    fig.tight_layout(rect=(0, 0, 1, 0.99))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def shift_table(states: dict[str, dict[str, np.ndarray]], demo_states: dict[str, np.ndarray]) -> dict:
    """Covariate shift (see :mod:`~lerobot_chopsticks.reproduce.shift`) of every agent and object."""
    references = {obj: ShiftReference(demo_states[obj]) for obj in OBJECTS}
    return {key: {obj: references[obj].shift(states[key][obj]) for obj in OBJECTS} for key in states}


def plot_shift(
    states: dict[str, dict[str, np.ndarray]], demo_states: dict[str, np.ndarray], shift: dict, path: Path
) -> None:
    """Fig. 4: rollout states of each pair against the demonstrations, after PCA (per object)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
                    label=f"{ROWS[key].label} (shift {shift[key][obj]:.2f})",
                )
            ax.set_title(f"{obj}: {ROWS[agent].label} vs {ROWS[reference].label}", fontsize=9)
            ax.legend(fontsize=7, markerscale=4, loc="best")
            ax.set_xlabel("PC 1")
            ax.set_ylabel("PC 2")
    fig.suptitle("Rollout states vs demonstration states (object-centric pose, PCA of the demonstrations)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
