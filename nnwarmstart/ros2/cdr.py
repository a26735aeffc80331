"""A ``nav_msgs/msg/Path`` written straight to its serialized form (little-endian CDR, as rmw_fastrtps sends it).

rclpy copies a Python message into C field by field: for a Path of 256 poses that costs about 2.7 ms
on this project's machines, more than the node's whole latency allowance over the planner. A
planner's path has one frame and one stamp for all its poses, so every pose record has the same layout
and the poses can be written with one numpy structured array (about 0.05 ms); ``Publisher.publish``
sends bytes as they are. ``tests/test_ros_node.py`` checks that rclpy reads back exactly the message
:func:`nnwarmstart.ros.path_message` describes.

Layout (CDR offsets count from the end of the 4-byte encapsulation header; each primitive is aligned
to its size): ``Header`` (``int32 sec``, ``uint32 nanosec``, ``string frame_id``: ``uint32`` length with
the NUL, the bytes, NUL), ``uint32`` pose count, then per pose a ``Header`` and 7 ``float64`` (position
x, y, z; orientation x, y, z, w) aligned to 8.
"""

from __future__ import annotations

import struct

import numpy as np

from ..errors import InputError

#: Encapsulation header of little-endian plain CDR.
CDR_LE = b"\x00\x01\x00\x00"
#: Largest ``int32`` seconds a ``builtin_interfaces/Time`` holds.
MAX_SEC = 2**31 - 1


def _pad(n: int, align: int) -> int:
    return (-n) % align


def _header(sec: int, nanosec: int, frame: bytes) -> bytes:
    return struct.pack("<iII", sec, nanosec, len(frame)) + frame


def path_cdr(xyt: np.ndarray, frame_id: str, sec: int = 0, nanosec: int = 0) -> bytes:
    """The serialized ``nav_msgs/msg/Path`` of poses ``xyt`` (M, >= 3: x [m], y [m], theta [rad]) in
    ``frame_id``, stamped ``sec`` [s] + ``nanosec`` [ns] (the path and every pose). Each pose's orientation
    is the rotation by theta about z (``nnwarmstart.ros.quaternion_from_yaw``); z is 0."""
    arr = np.asarray(xyt, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 3 or not np.all(np.isfinite(arr[:, :3])):
        raise InputError(f"poses must be a finite (M, >= 3) array of x, y, theta, got shape {arr.shape}")
    if not isinstance(frame_id, str) or "\x00" in frame_id:
        raise InputError(f"frame_id must be a string without NUL characters, got {frame_id!r}")
    if not (0 <= int(sec) <= MAX_SEC and 0 <= int(nanosec) < 1_000_000_000):
        raise InputError(f"stamp must be 0 <= sec <= {MAX_SEC} and 0 <= nanosec < 1e9, got {sec}, {nanosec}")
    frame = frame_id.encode("utf-8") + b"\x00"
    head = _header(int(sec), int(nanosec), frame)
    body = bytearray(head)
    body += bytes(_pad(len(body), 4))
    m = arr.shape[0]
    body += struct.pack("<I", m)
    if m == 0:
        return CDR_LE + bytes(body)
    values = np.zeros((m, 7))
    values[:, 0] = arr[:, 0]
    values[:, 1] = arr[:, 1]
    half = 0.5 * arr[:, 2]
    values[:, 5] = np.sin(half)
    values[:, 6] = np.cos(half)
    # the first record starts 4-aligned; it ends 8-aligned, and so does every later record, so those all
    # share one layout
    first_pad = _pad(len(body) + len(head), 8)
    body += head + bytes(first_pad) + values[0].tobytes()
    if m > 1:
        pad = _pad(len(head), 8)
        record = np.dtype({"names": ["head", "values"], "formats": [f"V{len(head)}", ("<f8", (7,))],
                           "offsets": [0, len(head) + pad], "itemsize": len(head) + pad + 56})
        rest = np.zeros(m - 1, dtype=record)
        rest["head"] = np.void(head)
        rest["values"] = values[1:]
        body += rest.tobytes()
    return CDR_LE + bytes(body)

