"""Wire format of the pose stream: what an external chopstick tracker sends to the robot.

One message is one UTF-8 JSON object, sent as one UDP datagram or written as one line of a file:

    {"seq": 17, "pose": [x, y, z, qw, qx, qy, qz, opening]}   target pose (``layout.ACTION_NAMES`` order:
                                                              m, unit quaternion, rad; robot base frame)
    {"seq": 18, "reset": true}                                 ask the sim to reset the scene

``seq`` is optional; when present it is an integer from 0 to ``MAX_SEQ`` (int64) that must increase
from one message to the next, so that datagrams reordered or replayed by the network are dropped
(the receiver takes a ``seq`` far below the last one for a restarted sender, see
``pose_stream.SEQ_RESTART_GAP``). A message has exactly one of ``pose`` or ``reset``. The quaternion must be unit length within a tolerance (a tracker's
float rounding passes, a wrong field order does not); it is then normalised and canonicalised
(qw >= 0). Anything else is rejected with a :class:`StreamMessageError` naming the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from lerobot_chopsticks.layout import ACTION_DIM, QUAT, canonicalize_quat

MAX_MESSAGE_BYTES = 4096
MAX_SEQ = 2**63 - 1  # a tracker's int64 counter; a larger one would lock out every later message
DEFAULT_QUAT_NORM_TOL = 1e-3
_KEYS = {"seq", "pose", "reset"}
_MAX_INT_COORDINATE = 2**53  # larger JSON integers are no coordinates (and overflow math.isfinite)


class StreamMessageError(ValueError):
    """A pose-stream message that is not valid; the message says which field and why."""


@dataclass(frozen=True)
class StreamMessage:
    seq: int | None
    pose: np.ndarray | None  # (8,) float64, quaternion canonical; None for a reset message
    reset: bool = False


def parse_message(raw: bytes | str, quat_norm_tol: float = DEFAULT_QUAT_NORM_TOL) -> StreamMessage:
    """Decode and validate one message; raise :class:`StreamMessageError` if it is malformed.

    Whatever one message contains, it raises nothing else: a message must never stop the loop.
    """
    try:
        return _parse(raw, quat_norm_tol)
    except StreamMessageError:
        raise
    except Exception as e:  # e.g. RecursionError of deeply nested JSON
        raise StreamMessageError(f"message cannot be decoded ({type(e).__name__}: {e})") from None


def _parse(raw: bytes | str, quat_norm_tol: float) -> StreamMessage:
    if isinstance(raw, bytes):
        if len(raw) > MAX_MESSAGE_BYTES:
            raise StreamMessageError(f"message is {len(raw)} bytes, more than {MAX_MESSAGE_BYTES}")
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise StreamMessageError(f"message is not UTF-8: {e}") from None
    try:
        obj = json.loads(raw)
    except json.JSONDecodeError as e:
        raise StreamMessageError(f"message is not JSON: {e}") from None
    if not isinstance(obj, dict):
        raise StreamMessageError(f"message must be a JSON object, got {type(obj).__name__}")
    unknown = set(obj) - _KEYS
    if unknown:
        raise StreamMessageError(f"unknown field(s) {sorted(unknown)}; allowed: {sorted(_KEYS)}")

    seq = obj.get("seq")
    if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ):
        raise StreamMessageError(f"field 'seq' must be an integer from 0 to {MAX_SEQ}, got {_short(seq)}")

    if ("pose" in obj) == ("reset" in obj):
        raise StreamMessageError("message must have exactly one of the fields 'pose' and 'reset'")
    if "reset" in obj:
        if obj["reset"] is not True:
            raise StreamMessageError(f"field 'reset' must be true, got {_short(obj['reset'])}")
        return StreamMessage(seq=seq, pose=None, reset=True)
    return StreamMessage(seq=seq, pose=_parse_pose(obj["pose"], quat_norm_tol))


def _parse_pose(values: object, quat_norm_tol: float) -> np.ndarray:
    if not isinstance(values, list) or len(values) != ACTION_DIM:
        got = f"{len(values)} values" if isinstance(values, list) else type(values).__name__
        raise StreamMessageError(f"field 'pose' must be a list of {ACTION_DIM} numbers, got {got}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise StreamMessageError(f"field 'pose'[{i}] must be a number, got {_short(v)}")
        if isinstance(v, int) and abs(v) > _MAX_INT_COORDINATE:
            raise StreamMessageError(f"field 'pose'[{i}] is out of range: {_short(v)}")
        if not math.isfinite(v):
            raise StreamMessageError(f"field 'pose'[{i}] is not finite: {v!r}")
    pose = np.asarray(values, dtype=np.float64)
    norm = float(np.linalg.norm(pose[QUAT]))
    if abs(norm - 1.0) > quat_norm_tol:
        raise StreamMessageError(
            f"field 'pose'[3:7] (qw, qx, qy, qz) must be a unit quaternion, norm is {norm:.6g} "
            f"(tolerance {quat_norm_tol:g})"
        )
    pose[QUAT] = canonicalize_quat(pose[QUAT])
    return pose


def _short(value: object, limit: int = 40) -> str:
    """``repr(value)``, cut: a rejected value may be a 4000-character number or list."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def encode_message(pose: np.ndarray | None = None, seq: int | None = None, reset: bool = False) -> bytes:
    """Encode a pose message (or, with ``reset=True``, a reset message), for senders and tests."""
    if (pose is None) == (not reset):
        raise ValueError("give exactly one of pose and reset=True")
    obj: dict[str, object] = {} if seq is None else {"seq": int(seq)}
    if reset:
        obj["reset"] = True
    else:
        obj["pose"] = [float(v) for v in np.asarray(pose, dtype=np.float64).reshape(-1)]
    return json.dumps(obj).encode("utf-8")
