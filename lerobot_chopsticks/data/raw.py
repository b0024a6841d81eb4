"""Raw demonstration files, one trajectory per file: ``.npz``, ``.csv`` and ``.parquet``.

The layouts are specified in docs/DATA.md. Every format carries the same named columns:
``timestamp``, the 11 state columns (``tip_x.pos`` ... ``object_z.pos``), the 8 action columns
(``action.tip_x.pos`` ... ``action.opening.pos``) and optional constant metadata columns
(``trajectory_id``, ``object``, ``placement``, ``seed``, ``success``, ``model_error_seed``).
A ``.npz`` may instead hold the stacked arrays ``observation.state`` (N, 11), ``action`` (N, 8)
and ``timestamp`` (N,). Readers raise RawDataError naming the file, row and field; the
numeric checks (NaN, norms, timestamps) are trajectory.validate_trajectory's.
"""

from __future__ import annotations

import csv
import logging
import os
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lerobot_chopsticks.data.trajectory import ACTION_COLUMNS, EpisodeInfo, RawDataError, Trajectory
from lerobot_chopsticks.layout import STATE_NAMES

SUFFIXES = (".npz", ".csv", ".parquet")
NUMERIC_COLUMNS: tuple[str, ...] = ("timestamp", *STATE_NAMES, *ACTION_COLUMNS)

logger = logging.getLogger(__name__)


def _parse_bool(text: str) -> bool:
    lowered = str(text).strip().lower()
    if lowered in ("1", "true", "yes"):
        return True
    if lowered in ("0", "false", "no"):
        return False
    raise ValueError(f"not a boolean: {text!r}")


def _parse_int(value: object) -> int:
    """An integer, also written as an integral float (3.0); 3.7 is refused, not truncated to 3."""
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            value = float(value)
    if isinstance(value, float) and not value.is_integer():
        raise ValueError(f"not an integer: {value!r}")
    return int(value)


# Optional per-file metadata columns and how to parse one of their values.
META_PARSERS: dict[str, Callable[[str], object]] = {
    "trajectory_id": str,
    "object": str,
    "placement": str,
    "seed": _parse_int,
    "success": _parse_bool,
    "model_error_seed": _parse_int,
}


def find_raw_files(src: Path) -> list[Path]:
    """``src`` itself if it is a file, else every raw file below it (sorted, recursive).

    Symbolic links are followed, to files and to folders (``Path.rglob`` follows neither and
    ``is_file`` is False for a dangling link, so both were skipped without a word). Each real
    folder is searched once, so a link to a folder above it ends instead of looping, and a folder
    linked twice gives its files once. A dangling link raises FileNotFoundError naming it: what it
    pointed to cannot be known, so it may have been the demonstrations.
    """
    src = Path(src)
    if src.is_file():
        return [src]
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: no such file or directory")
    files, searched = [], {}
    for folder, subfolders, names in os.walk(src, followlinks=True):
        stat = os.stat(folder)
        first = searched.setdefault((stat.st_dev, stat.st_ino), folder)
        if first != folder:
            logger.warning(f"{folder}: the folder {first} again (through a symbolic link); searched once")
            subfolders.clear()
            continue
        subfolders.sort()  # the first path to a folder linked twice does not depend on the listing
        for path in (Path(folder, name) for name in names):
            if path.is_symlink() and not path.exists():
                raise FileNotFoundError(
                    f"{path}: a symbolic link to {os.readlink(path)}, which does not exist"
                )
            if path.suffix in SUFFIXES:
                files.append(path)
    return sorted(p for p in files if p.is_file())


def _metadata(source: str, columns: Mapping[str, np.ndarray], default_id: str) -> EpisodeInfo:
    values: dict[str, object] = {"trajectory_id": default_id, "object": "", "source": source}
    for name, parse in META_PARSERS.items():
        if name not in columns:
            continue
        column = np.atleast_1d(np.asarray(columns[name]))
        if column.size == 0:  # no rows: validation reports the empty trajectory
            continue
        differs = column != column[0]
        if differs.any():
            row = int(np.argmax(differs))
            raise RawDataError(
                source, f"metadata must be constant, {column[row]!r} differs from {column[0]!r}", row, name
            )
        try:
            values[name] = parse(column[0].item() if isinstance(column[0], np.generic) else column[0])
        except ValueError as err:
            raise RawDataError(source, f"bad value: {err}", row=0, field=name) from None
    return EpisodeInfo(**values)


def _from_columns(source: str, columns: Mapping[str, np.ndarray], default_id: str) -> Trajectory:
    missing = [name for name in NUMERIC_COLUMNS if name not in columns]
    if missing:
        raise RawDataError(source, f"missing column(s) {', '.join(missing)}", field=missing[0])
    arrays = {name: np.asarray(columns[name]) for name in NUMERIC_COLUMNS}
    for name, array in arrays.items():
        if array.ndim != 1:
            raise RawDataError(source, f"column has shape {array.shape}, expected (N,)", field=name)
    length = len(arrays["timestamp"])
    for name, array in arrays.items():
        if len(array) != length:
            raise RawDataError(
                source,
                f"column has {len(array)} rows but timestamp has {length}",
                row=min(len(array), length),
                field=name,
            )
    return Trajectory(
        info=_metadata(source, columns, default_id),
        states=np.stack([arrays[n] for n in STATE_NAMES], axis=1).reshape(length, len(STATE_NAMES)),
        actions=np.stack([arrays[n] for n in ACTION_COLUMNS], axis=1).reshape(length, len(ACTION_COLUMNS)),
        timestamps=arrays["timestamp"],
    )


def _read_npz(path: Path, source: str, default_id: str) -> Trajectory:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise RawDataError(source, f"unreadable or truncated .npz ({err})") from None
    if "observation.state" not in arrays:
        return _from_columns(source, arrays, default_id)
    for name in ("action", "timestamp"):
        if name not in arrays:
            raise RawDataError(source, f"missing array {name} (stacked layout)", field=name)
    return Trajectory(
        info=_metadata(source, arrays, default_id),
        states=arrays["observation.state"],
        actions=arrays["action"],
        timestamps=arrays["timestamp"],
    )


def _read_csv(path: Path, source: str, default_id: str) -> Trajectory:
    # utf-8-sig: spreadsheet programs start UTF-8 files with a byte-order mark.
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise RawDataError(source, f"unreadable .csv ({err})") from None
    while rows and not rows[-1]:  # blank lines at the end of the file
        rows.pop()
    if not rows:
        raise RawDataError(source, "empty file (no header row)")
    header, body = [name.strip() for name in rows[0]], rows[1:]
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise RawDataError(source, "column appears more than once in the header", field=repeated[0])
    for row, fields in enumerate(body):
        if len(fields) != len(header):
            raise RawDataError(
                source, f"{len(fields)} fields but the header has {len(header)} (truncated file?)", row=row
            )
    columns: dict[str, np.ndarray] = {}
    for col, name in enumerate(header):
        texts = [fields[col] for fields in body]
        if name not in NUMERIC_COLUMNS:
            columns[name] = np.array(texts, dtype=str)
            continue
        try:
            columns[name] = np.array(texts, dtype=np.float64)
        except ValueError:
            row = next(r for r, text in enumerate(texts) if not _is_float(text))
            raise RawDataError(source, f"not a number: {texts[row]!r}", row=row, field=name) from None
    return _from_columns(source, columns, default_id)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_parquet(path: Path, source: str, default_id: str) -> Trajectory:
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        raise RawDataError(source, f"unreadable or truncated .parquet ({err})") from None
    columns: dict[str, np.ndarray] = {}
    for name in table.column_names:
        column = table.column(name)
        if column.null_count:
            row = int(np.argmax(column.is_null().to_numpy(zero_copy_only=False)))
            raise RawDataError(source, "missing value (null)", row=row, field=name)
        if (
            name in NUMERIC_COLUMNS
            and not pa.types.is_floating(column.type)
            and not pa.types.is_integer(column.type)
        ):
            raise RawDataError(source, f"column of type {column.type} is not numeric", field=name)
        columns[name] = column.to_numpy(zero_copy_only=False)
    return _from_columns(source, columns, default_id)


READERS: dict[str, Callable[[Path, str, str], Trajectory]] = {
    ".npz": _read_npz,
    ".csv": _read_csv,
    ".parquet": _read_parquet,
}


def read_raw(path: Path, root: Path | None = None) -> Trajectory:
    """Read one raw trajectory. Its default trajectory id is the path relative to ``root``
    (or the file name) without the suffix; a ``trajectory_id`` column overrides it."""
    path = Path(path)
    source = str(path)
    if path.suffix not in READERS:
        raise RawDataError(source, f"unknown file type '{path.suffix}' (accepted: {', '.join(SUFFIXES)})")
    relative = path.relative_to(root) if root is not None and path.is_relative_to(root) else Path(path.name)
    return READERS[path.suffix](path, source, relative.with_suffix("").as_posix())


def trajectory_columns(traj: Trajectory, fps: int) -> dict[str, np.ndarray]:
    """The named columns of ``traj`` as written by :func:`write_raw` (timestamps on the fps grid if absent)."""
    n = len(traj)
    timestamps = traj.timestamps if traj.timestamps is not None else np.arange(n) / fps
    columns = {"timestamp": np.asarray(timestamps, dtype=np.float64)}
    columns.update({name: traj.states[:, j] for j, name in enumerate(STATE_NAMES)})
    columns.update({name: traj.actions[:, j] for j, name in enumerate(ACTION_COLUMNS)})
    info = traj.info
    meta = {
        "trajectory_id": info.trajectory_id,
        "object": info.object,
        "placement": info.placement,
        "seed": info.seed,
        "success": info.success,
        "model_error_seed": info.model_error_seed,
    }
    columns.update({name: np.full(n, value) for name, value in meta.items()})
    return columns


def write_raw(traj: Trajectory, path: Path, fps: int) -> None:
    """Write ``traj`` in the column layout of ``path``'s suffix (for exports, tests and benchmarks)."""
    path = Path(path)
    columns = trajectory_columns(traj, fps)
    if path.suffix == ".npz":
        np.savez(path, **columns)
    elif path.suffix == ".csv":
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            writer.writerows(zip(*(_csv_values(v) for v in columns.values()), strict=True))
    elif path.suffix == ".parquet":
        pq.write_table(pa.table(columns), path)
    else:
        raise ValueError(f"{path}: unknown file type '{path.suffix}' (accepted: {', '.join(SUFFIXES)})")


def _csv_values(column: np.ndarray) -> list[str]:
    # repr of a Python float round-trips exactly; booleans as true/false.
    if column.dtype == bool:
        return ["true" if v else "false" for v in column]
    return [repr(v) if isinstance(v, float) else str(v) for v in column.tolist()]
