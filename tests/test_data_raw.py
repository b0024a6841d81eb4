"""Raw trajectory files (npz / csv / parquet) and the checks every trajectory must pass."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from lerobot_chopsticks.data.raw import read_raw, trajectory_columns, write_raw
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.trajectory import (
    ACTION_COLUMNS,
    EpisodeInfo,
    RawDataError,
    check_collection,
    validate_trajectory,
)
from lerobot_chopsticks.layout import OBJECT, OPENING, QUAT, STATE_NAMES

FPS = 100


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".parquet"])
def test_write_read_round_trip_is_exact(tmp_path, suffix):
    traj = synthetic_trajectory(3, length=40)
    path = tmp_path / f"demo{suffix}"
    write_raw(traj, path, FPS)
    back = read_raw(path)
    np.testing.assert_array_equal(back.states, traj.states)
    np.testing.assert_array_equal(back.actions, traj.actions)
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    assert back.info == replace(traj.info, source=str(path))


def test_stacked_npz_layout_and_default_id(tmp_path):
    traj = synthetic_trajectory(0, length=10)
    path = tmp_path / "run1" / "t7.npz"
    path.parent.mkdir()
    np.savez(path, **{"observation.state": traj.states, "action": traj.actions, "timestamp": traj.timestamps})
    back = read_raw(path, root=tmp_path)
    np.testing.assert_array_equal(back.states, traj.states)
    assert back.info.trajectory_id == "run1/t7"  # path below the source directory, no suffix
    assert back.info.object == ""  # no object column: convert takes the declared one


def _error(func, *args) -> RawDataError:
    with pytest.raises(RawDataError) as info:
        func(*args)
    return info.value


def _validate(traj):
    return validate_trajectory(traj, FPS)


def test_nan_and_inf_are_located():
    traj = synthetic_trajectory(0, length=20)
    traj.states[5, 1] = np.nan
    err = _error(_validate, traj)
    assert (err.row, err.field) == (5, STATE_NAMES[1]) and "not finite" in str(err)
    traj = synthetic_trajectory(0, length=20)
    traj.actions[7, 7] = np.inf
    err = _error(_validate, traj)
    assert (err.row, err.field) == (7, ACTION_COLUMNS[OPENING])


def test_wrong_dimensionality():
    traj = synthetic_trajectory(0, length=20)
    err = _error(_validate, replace(traj, states=traj.states[:, :10]))
    assert err.field == "observation.state" and "(N, 11)" in str(err)
    err = _error(_validate, replace(traj, actions=traj.actions[:, :, None]))
    assert err.field == "action"


def test_states_and_actions_of_different_lengths():
    traj = synthetic_trajectory(0, length=20)
    err = _error(_validate, replace(traj, actions=traj.actions[:-2], timestamps=None))
    assert (err.row, err.field) == (18, "action") and "20 states but 18 actions" in str(err)


@pytest.mark.parametrize("length", [0, 1])
def test_empty_and_one_frame_trajectories(length):
    traj = synthetic_trajectory(0, length=5)
    err = _error(
        _validate, replace(traj, states=traj.states[:length], actions=traj.actions[:length], timestamps=None)
    )
    assert f"{length} frame(s)" in str(err)


def test_quaternion_renormalised_within_tolerance_else_error():
    traj = synthetic_trajectory(0, length=20)
    traj.states[3, QUAT] *= 1.0005
    traj.actions[4, QUAT] *= -1.0  # same rotation: canonicalised to qw >= 0
    fixed = _validate(traj)
    np.testing.assert_allclose(np.linalg.norm(fixed.states[:, QUAT], axis=1), 1.0, atol=1e-12)
    assert (fixed.actions[:, QUAT.start] >= 0).all()
    traj.states[9, QUAT] *= 1.01
    err = _error(_validate, traj)
    assert (err.row, err.field) == (9, STATE_NAMES[QUAT.start]) and "off unit norm" in str(err)


def test_timestamps_not_increasing_or_off_grid():
    traj = synthetic_trajectory(0, length=20)
    traj.timestamps[6] = traj.timestamps[5]
    err = _error(_validate, traj)
    assert (err.row, err.field) == (6, "timestamp") and "not increasing" in str(err)
    traj = synthetic_trajectory(0, length=20)
    traj.timestamps[12:] += 0.004  # a late frame: on no 100 Hz grid point
    err = _error(_validate, traj)
    assert (err.row, err.field) == (12, "timestamp") and "off the 100 fps grid" in str(err)
    traj = synthetic_trajectory(0, length=20)
    traj.timestamps[12:] += 0.0004  # jitter within the tolerance is accepted
    _validate(traj)


def test_duplicate_ids_and_mixed_objects():
    infos = [
        EpisodeInfo("a", "ball14", source="a.csv"),
        EpisodeInfo("a", "ball14", source="a.npz"),
        EpisodeInfo("b", "cube", source="b.csv"),
        EpisodeInfo("c", "ball14", source="c.csv"),
    ]
    errors = check_collection(infos, declared_object="ball14", existing_ids=["c"])
    assert [(e.source, e.field) for e in errors] == [
        ("a.npz", "trajectory_id"),
        ("b.csv", "object"),
        ("c.csv", "trajectory_id"),
    ]
    assert "declared" in errors[1].message and "existing dataset" in errors[2].message
    # Nothing declared: the first trajectory's object is the reference.
    errors = check_collection(infos[2:3] + infos[:1], declared_object=None)
    assert [(e.source, e.field) for e in errors] == [("a.csv", "object")]


def test_missing_columns_and_arrays(tmp_path):
    traj = synthetic_trajectory(0, length=10)
    path = tmp_path / "t.csv"
    write_raw(traj, path, FPS)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    drop = header.index(ACTION_COLUMNS[OPENING])
    path.write_text(
        "\n".join(",".join(f for j, f in enumerate(line.split(",")) if j != drop) for line in lines)
    )
    err = _error(read_raw, path)
    assert err.field == ACTION_COLUMNS[OPENING] and str(path) in str(err) and "missing column" in str(err)
    npz = tmp_path / "t.npz"
    np.savez(npz, **{"observation.state": traj.states, "timestamp": traj.timestamps})
    assert _error(read_raw, npz).field == "action"


def test_column_npz_with_2d_column_or_short_column(tmp_path):
    traj = synthetic_trajectory(0, length=10)
    path = tmp_path / "t.npz"
    write_raw(traj, path, FPS)
    arrays = dict(np.load(path))
    np.savez(path, **{**arrays, STATE_NAMES[2]: arrays[STATE_NAMES[2]][:, None]})
    assert _error(read_raw, path).field == STATE_NAMES[2]
    np.savez(path, **{**arrays, STATE_NAMES[OBJECT.start]: arrays[STATE_NAMES[OBJECT.start]][:7]})
    err = _error(read_raw, path)
    assert (err.row, err.field) == (7, STATE_NAMES[OBJECT.start])


def test_truncated_and_unreadable_files(tmp_path):
    traj = synthetic_trajectory(0, length=50)
    for suffix in (".npz", ".parquet"):
        path = tmp_path / f"t{suffix}"
        write_raw(traj, path, FPS)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        err = _error(read_raw, path)
        assert str(path) in str(err) and ("truncated" in str(err) or "unreadable" in str(err))
    path = tmp_path / "t.csv"
    write_raw(traj, path, FPS)
    path.write_text(path.read_text()[:-300])  # cut inside the last line
    err = _error(read_raw, path)
    assert err.row is not None and "truncated" in str(err)
    path.write_bytes(b"\xff\xfe\x00garbage")
    assert "unreadable" in str(_error(read_raw, path))
    path.write_text("")
    assert "empty file" in str(_error(read_raw, path))


def test_csv_non_numeric_value_and_non_constant_metadata(tmp_path):
    traj = synthetic_trajectory(0, length=10)
    path = tmp_path / "t.csv"
    write_raw(traj, path, FPS)
    lines = path.read_text().splitlines()
    col = lines[0].split(",").index(STATE_NAMES[QUAT.start + 1])
    fields = lines[4].split(",")
    fields[col] = "abc"
    lines[4] = ",".join(fields)
    path.write_text("\n".join(lines))
    err = _error(read_raw, path)
    assert (err.row, err.field) == (3, STATE_NAMES[QUAT.start + 1])  # line 5 of the file is frame 3
    write_raw(replace(traj, info=replace(traj.info, object="cube")), path, FPS)
    lines = path.read_text().splitlines()
    lines[6] = lines[6].replace("cube", "ball20")
    path.write_text("\n".join(lines))
    err = _error(read_raw, path)
    assert (err.row, err.field) == (5, "object") and "constant" in str(err)


def test_csv_repeated_column(tmp_path):
    path = tmp_path / "t.csv"
    write_raw(synthetic_trajectory(0, length=5), path, FPS)
    lines = path.read_text().splitlines()
    lines = [line + "," + line.split(",")[1] for line in lines]  # the first state column again
    path.write_text("\n".join(lines))
    err = _error(read_raw, path)
    assert err.field == STATE_NAMES[0] and "more than once" in str(err)


def test_unknown_suffix(tmp_path):
    path = tmp_path / "t.h5"
    path.write_bytes(b"")
    assert "unknown file type" in str(_error(read_raw, path))


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".parquet"])
def test_an_integral_float_seed_is_read_a_non_integral_one_refused(tmp_path, suffix):
    traj = synthetic_trajectory(0, length=5)
    path = tmp_path / f"t{suffix}"
    for seed in (3.0, 3.7):
        write_raw(traj, path, FPS)
        if suffix == ".csv":
            path.write_text(path.read_text().replace(",unknown,0,", f",unknown,{seed},"))
        else:
            columns = {**trajectory_columns(traj, FPS), "seed": np.full(5, seed)}
            if suffix == ".npz":
                np.savez(path, **columns)
            else:
                pq.write_table(pa.table(columns), path)
        if seed == 3.0:
            assert read_raw(path).info.seed == 3
        else:
            err = _error(read_raw, path)
            assert (err.source, err.field) == (str(path), "seed") and "3.7" in str(err)


def test_csv_with_a_byte_order_mark_and_a_trailing_blank_line(tmp_path):
    traj = synthetic_trajectory(0, length=5)
    path = tmp_path / "t.csv"
    write_raw(traj, path, FPS)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes() + b"\r\n")
    back = read_raw(path)
    np.testing.assert_array_equal(back.states, traj.states)
    assert back.info == replace(traj.info, source=str(path))
