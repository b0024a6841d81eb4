"""Table I with the paper's numbers beside ours, the 5 x 5 success heatmaps, and Fig. 4 (shift)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lerobot_chopsticks.reproduce.shift import covariate_shift, pca_basis, relative_pose

OBJECTS = ("cube", "ball20", "ball14")
OBJECT_LABELS = {"cube": "Cube", "ball20": "Ball ⌀20 mm", "ball14": "Ball ⌀14 mm"}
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
# Fig. 4's pairs: (agent, reference agent).
SHIFT_PAIRS: tuple[tuple[str, str], ...] = (
    ("knn_objc", "bc_objc"),
    ("bc_objc", "bc_objc_noise"),
    ("ensemble", "bc_objc_noise"),
)


def table_rows(results: dict[str, dict[str, dict]]) -> list[dict]:
    """One row per agent: our and the paper's success per object and over all trials."""
    rows = []
    for key, label in ROWS:
        ours = {obj: results[key][obj]["success_rate"] for obj in OBJECTS}
        trials = [s for obj in OBJECTS for s in results[key][obj]["successes"]]
        ours["all"] = 100.0 * float(np.mean(trials))
        rows.append({"agent": key, "label": label, "sim": ours, "paper": PAPER_TABLE_I[key]})
    return rows


def table_markdown(rows: list[dict]) -> str:
    header = ["Method"] + [f"{OBJECT_LABELS.get(c, 'All')} sim / paper" for c in (*OBJECTS, "all")]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [f"{row['sim'][c]:.1f} / {row['paper'][c]:g}" for c in (*OBJECTS, "all")]
        lines.append("| " + " | ".join([row["label"], *cells]) + " |")
    return "\n".join(lines) + "\n"


def write_table(results: dict[str, dict[str, dict]], out_dir: Path) -> str:
    """Write table_1.md and table_1.json; return the markdown."""
    rows = table_rows(results)
    markdown = table_markdown(rows)
    (out_dir / "table_1.md").write_text(markdown)
    (out_dir / "table_1.json").write_text(json.dumps(rows, indent=2))
    return markdown


def success_grid(successes: list[bool], seeds: list[int], size: int = 5) -> np.ndarray:
    """Success per grid cell (rows along x, away from the robot); NaN for unvisited cells."""
    grid = np.full((size, size), np.nan)
    for ok, seed in zip(successes, seeds, strict=True):
        row, col = divmod(seed % (size * size), size)
        grid[row, col] = float(ok)
    return grid


def plot_heatmaps(results: dict[str, dict[str, dict]], path: Path) -> None:
    """A 5 x 5 success map per agent (rows) and object (columns); the robot sits below each map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(ROWS), len(OBJECTS), figsize=(2.2 * len(OBJECTS), 2.0 * len(ROWS)))
    for i, (key, label) in enumerate(ROWS):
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
