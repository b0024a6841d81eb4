"""Every seed range of the project, in one place: each range is far from the others, so that no
evaluation repeats a demonstration's placement, home jitter or actuation-noise stream.

- environment seeds: demonstrations 0.., the Table I grid 100 000.. (a multiple of 25, so trial i
  is in grid cell i mod 25), validation placements 200 000.. (uniform random, never the grid:
  what experiments tune and choose on), DAgger's rollouts 300 000.. (10 000 per round), a replay
  1 000 000 above its demonstration's seed;
- training seeds: 1000.. (``lerobot-train --seed``; the configs' own seed is the first).
"""

from __future__ import annotations

EVAL_START_SEED = 100_000
VALIDATION_START_SEED = 200_000
DAGGER_START_SEED = 300_000
DAGGER_ROUND_SEEDS = 10_000  # seeds per DAgger round: at most this many episodes per round
REPLAY_SEED_OFFSET = 1_000_000

TRAINING_SEED = 1000  # the seed of every configs/*.json


def training_seeds(n: int) -> list[int]:
    """The training seeds of a row of ``n`` agents: 1000, 1001, ...; the first is the configs'."""
    if n < 1:
        raise ValueError(f"seeds must be at least 1, got {n}")
    return [TRAINING_SEED + i for i in range(n)]
