"""One demonstration in memory, its per-episode metadata, and the checks it must pass before
anything is written (shared by ``collect`` and ``convert``).

Errors name the file (``source``), the row (0-based frame index) and the field (the raw column
name, e.g. ``quat_w.pos`` or ``action.tip_x.pos``; see docs/DATA.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lerobot_chopsticks.layout import ACTION_NAMES, QUAT, STATE_NAMES, canonicalize_quat

ACTION_COLUMNS: tuple[str, ...] = tuple(f"action.{name}" for name in ACTION_NAMES)

DEFAULT_QUAT_TOLERANCE = 1e-3  # | |q| - 1 | up to this is renormalised; beyond it is an error
DEFAULT_TIMESTAMP_TOLERANCE_S = 1e-3  # max distance of a timestamp from the fps grid


class RawDataError(ValueError):
    """A problem with one trajectory, located by file, row and field."""

    def __init__(self, source: str, message: str, row: int | None = None, field: str | None = None):
        self.source, self.message, self.row, self.field = source, message, row, field
        where = "".join(
            [f", row {row}" if row is not None else "", f", field '{field}'" if field is not None else ""]
        )
        super().__init__(f"{source}{where}: {message}")


@dataclass(frozen=True)
class EpisodeInfo:
    """Per-episode metadata, stored as extra columns of the dataset's ``meta/episodes`` parquet."""

    trajectory_id: str
    object: str
    placement: str = "unknown"  # "random", "grid" or "unknown"
    seed: int = -1  # env reset seed; -1 = unknown (recorded elsewhere)
    success: bool = True
    model_error_seed: int = -1  # which simulated "physical robot"; -1 = unknown / real robot
    source: str = ""  # raw file, "sim", dart_source(...) or dagger_source(...)


def dart_source(pos_std: float, opening_std: float) -> str:
    """``source`` of a DART episode: the executed action carried this noise, the label did not."""
    return f"sim_dart:pos={pos_std:g},opening={opening_std:g}"


def dagger_source(round_index: int) -> str:
    """``source`` of a DAgger episode: a rollout of the agent of round ``round_index - 1``."""
    return f"sim_dagger:round={round_index}"


@dataclass
class Trajectory:
    """``states`` (N, 11) and ``actions`` (N, 8) in the layout.py order; ``timestamps`` (N,) in s
    (None: on the fps grid by construction); ``images`` (N, H, W, 3) uint8 or None."""

    info: EpisodeInfo
    states: np.ndarray
    actions: np.ndarray
    timestamps: np.ndarray | None = None
    images: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.states)


def _check_matrix(source: str, array: np.ndarray, names: Sequence[str], what: str) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim != 2 or array.shape[1] != len(names):
        raise RawDataError(source, f"{what} has shape {array.shape}, expected (N, {len(names)})", field=what)
    if not np.issubdtype(array.dtype, np.number):
        raise RawDataError(source, f"{what} is not numeric (dtype {array.dtype})", field=what)
    array = array.astype(np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise RawDataError(source, f"value {array[row, col]} is not finite", row=int(row), field=names[col])
    return array


def _unit_quaternions(source: str, matrix: np.ndarray, names: Sequence[str], tolerance: float) -> None:
    """Renormalise (and sign-canonicalise, qw >= 0) the quaternion columns in place."""
    norms = np.linalg.norm(matrix[:, QUAT], axis=1)
    off = np.abs(norms - 1.0) > tolerance
    if off.any():
        row = int(np.argmax(off))
        raise RawDataError(
            source,
            f"quaternion norm {norms[row]:.6g} is off unit norm by more than {tolerance:g}",
            row=row,
            field=names[QUAT.start],
        )
    matrix[:, QUAT] = canonicalize_quat(matrix[:, QUAT])


def _check_timestamps(source: str, timestamps: np.ndarray, n: int, fps: int, tolerance_s: float) -> None:
    timestamps = np.asarray(timestamps)
    if timestamps.shape != (n,):
        raise RawDataError(
            source, f"timestamp has shape {timestamps.shape}, expected ({n},)", field="timestamp"
        )
    if not np.issubdtype(timestamps.dtype, np.number):
        raise RawDataError(source, f"timestamp is not numeric (dtype {timestamps.dtype})", field="timestamp")
    timestamps = timestamps.astype(np.float64)
    if not np.isfinite(timestamps).all():
        row = int(np.argmin(np.isfinite(timestamps)))
        raise RawDataError(source, f"value {timestamps[row]} is not finite", row=row, field="timestamp")
    steps = np.diff(timestamps)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 1
        raise RawDataError(
            source,
            f"timestamps not increasing ({timestamps[row - 1]:.6f} s then {timestamps[row]:.6f} s)",
            row=row,
            field="timestamp",
        )
    grid = timestamps[0] + np.arange(n) / fps
    off = np.abs(timestamps - grid) > tolerance_s
    if off.any():
        row = int(np.argmax(off))
        raise RawDataError(
            source,
            f"timestamp {timestamps[row]:.6f} s is {timestamps[row] - grid[row]:+.6f} s off the {fps} fps grid "
            f"(expected {grid[row]:.6f} s within {tolerance_s:g} s)",
            row=row,
            field="timestamp",
        )


def validate_trajectory(
    traj: Trajectory,
    fps: int,
    quat_tolerance: float = DEFAULT_QUAT_TOLERANCE,
    timestamp_tolerance_s: float = DEFAULT_TIMESTAMP_TOLERANCE_S,
) -> Trajectory:
    """Check one trajectory and return it with float64 arrays and unit, qw >= 0 quaternions.

    Raises RawDataError for: wrong dimensionality, states and actions of different lengths,
    fewer than 2 frames, NaN/inf, quaternions off unit norm beyond ``quat_tolerance``,
    timestamps not increasing or off the fps grid, and images of the wrong shape or length.
    """
    source = traj.info.source or traj.info.trajectory_id
    states = _check_matrix(source, traj.states, STATE_NAMES, "observation.state")
    actions = _check_matrix(source, traj.actions, ACTION_COLUMNS, "action")
    if len(states) != len(actions):
        shorter = "action" if len(actions) < len(states) else "observation.state"
        raise RawDataError(
            source,
            f"{len(states)} states but {len(actions)} actions",
            row=min(len(states), len(actions)),
            field=shorter,
        )
    if len(states) < 2:
        raise RawDataError(source, f"trajectory has {len(states)} frame(s), at least 2 are needed")
    _unit_quaternions(source, states, STATE_NAMES, quat_tolerance)
    _unit_quaternions(source, actions, ACTION_COLUMNS, quat_tolerance)
    if traj.timestamps is not None:
        _check_timestamps(source, traj.timestamps, len(states), fps, timestamp_tolerance_s)
    if traj.images is not None:
        images = np.asarray(traj.images)
        if (
            images.ndim != 4
            or images.shape[0] != len(states)
            or images.shape[3] != 3
            or images.dtype != np.uint8
        ):
            raise RawDataError(
                source,
                f"images have shape {images.shape} and dtype {images.dtype}, expected ({len(states)}, H, W, 3) uint8",
                field="images",
            )
    return replace(traj, states=states, actions=actions)


def check_collection(
    infos: Iterable[EpisodeInfo], declared_object: str | None, existing_ids: Iterable[str] = ()
) -> list[RawDataError]:
    """Cross-trajectory checks: duplicate trajectory ids (also against ``existing_ids`` of the
    dataset being appended to) and mixed objects (all must equal ``declared_object``, or, if
    none is declared, the first one). Returns one error per offending trajectory."""
    errors = []
    seen: dict[str, str] = dict.fromkeys(existing_ids, "the existing dataset")
    expected = declared_object
    for info in infos:
        where = info.source or info.trajectory_id
        if info.trajectory_id in seen:
            errors.append(
                RawDataError(
                    where,
                    f"duplicate trajectory id '{info.trajectory_id}' (also in {seen[info.trajectory_id]})",
                    field="trajectory_id",
                )
            )
            continue
        seen[info.trajectory_id] = where
        if expected is None:
            expected = info.object
        elif info.object != expected:
            reason = "declared" if declared_object is not None else "the first trajectory's object"
            errors.append(
                RawDataError(where, f"object '{info.object}' but '{expected}' is {reason}", field="object")
            )
    return errors
