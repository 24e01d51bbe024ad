"""ROS message building blocks shared by the log writers and readers: type stores, schemas, poses <-> messages.

Messages are built and serialised with rosbags' type stores (ROS 2 Humble for CDR, ROS 1 Noetic for ROS 1), and
read back by whichever library holds the log; the pose helpers accept any reader's message objects.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from .pointcloud2 import PackedCloud, seconds_to_ns, stamp_seconds

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
PATH = "nav_msgs/msg/Path"
POSE_TYPES = (POSE_STAMPED, ODOMETRY, TF_MESSAGE)
# rosbags' Noetic store lacks tf2_msgs; its ROS 1 definition (the md5 ROS 1 tools expect follows from it)
_TF_MESSAGE_ROS1 = "geometry_msgs/TransformStamped[] transforms\n"


@functools.cache
def typestore(profile: str = "ros2") -> Any:
    """rosbags' type store of the profile: 'ros2' (Humble) or 'ros1' (Noetic)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if profile == "ros1" else Stores.ROS2_HUMBLE)
    if TF_MESSAGE not in ts.types:
        ts.register(get_types_from_msg(_TF_MESSAGE_ROS1, TF_MESSAGE))
    return ts


def normalize_type(name: str) -> str:
    """'sensor_msgs/PointCloud2' (ROS 1) or 'sensor_msgs/msg/PointCloud2' -> the ROS 2 form."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def schema_text(typename: str, profile: str) -> tuple[str, str]:
    """(schema name, message definition text) as an MCAP schema of the profile stores it."""
    text, _ = typestore(profile).generate_msgdef(typename, ros_version=1 if profile == "ros1" else 2)
    name = typename.replace("/msg/", "/") if profile == "ros1" else typename
    return name, text


def serialize(msg: Any, typename: str, profile: str) -> bytes:
    """CDR (ros2) or ROS 1 bytes of a rosbags message object."""
    ts = typestore(profile)
    raw = ts.serialize_ros1(msg, typename) if profile == "ros1" else ts.serialize_cdr(msg, typename)
    return bytes(raw)


def _time(ts: Any, stamp: float) -> Any:
    ns = seconds_to_ns(stamp)
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(ts: Any, stamp: float, frame_id: str, seq: int = 0) -> Any:
    Header = ts.types["std_msgs/msg/Header"]
    kw: dict[str, Any] = {"stamp": _time(ts, stamp), "frame_id": frame_id}
    if "seq" in Header.__dataclass_fields__:
        kw["seq"] = seq
    return Header(**kw)


def cloud_message(packed: PackedCloud, stamp: float, frame_id: str, profile: str = "ros2", seq: int = 0) -> Any:
    """A rosbags sensor_msgs/PointCloud2 holding ``packed``."""
    ts = typestore(profile)
    PF = ts.types["sensor_msgs/msg/PointField"]
    return ts.types[POINTCLOUD2](
        header=header(ts, stamp, frame_id, seq),
        height=packed.height,
        width=packed.width,
        fields=[PF(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in packed.fields],
        is_bigendian=packed.is_bigendian,
        point_step=packed.point_step,
        row_step=packed.row_step,
        data=np.frombuffer(packed.data, dtype=np.uint8),
        is_dense=packed.is_dense,
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) unit quaternion of a rotation matrix (Shepperd's method, numerically stable)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    qa = np.asarray(q)
    return qa / np.linalg.norm(qa)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of an (x, y, z, w) quaternion (normalised first)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_message(pose: np.ndarray, stamp: float, frame_id: str, profile: str = "ros2", seq: int = 0) -> Any:
    """A rosbags geometry_msgs/PoseStamped of a 4x4 pose."""
    ts = typestore(profile)
    pose = np.asarray(pose, dtype=np.float64)
    q = matrix_to_quaternion(pose[:3, :3])
    t = pose[:3, 3]
    return ts.types[POSE_STAMPED](
        header=header(ts, stamp, frame_id, seq),
        pose=ts.types["geometry_msgs/msg/Pose"](
            position=ts.types["geometry_msgs/msg/Point"](x=t[0], y=t[1], z=t[2]),
            orientation=ts.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def _pose_parts(ts: Any, pose: np.ndarray) -> tuple[Any, Any]:
    """(translation, quaternion message) of a 4x4 pose."""
    pose = np.asarray(pose, dtype=np.float64)
    q = matrix_to_quaternion(pose[:3, :3])
    return pose[:3, 3], ts.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])


def tf_message(pose: np.ndarray, stamp: float, parent: str, child: str, profile: str = "ros2") -> Any:
    """A tf2_msgs/TFMessage holding one transform parent <- child (the 4x4 ``pose``)."""
    ts = typestore(profile)
    t, q = _pose_parts(ts, pose)
    tr = ts.types["geometry_msgs/msg/Transform"](
        translation=ts.types["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]), rotation=q
    )
    stamped = ts.types["geometry_msgs/msg/TransformStamped"](
        header=header(ts, stamp, parent), child_frame_id=child, transform=tr
    )
    return ts.types[TF_MESSAGE](transforms=[stamped])


def path_message(poses: np.ndarray, stamps: np.ndarray, frame_id: str, profile: str = "ros2") -> Any:
    """A nav_msgs/Path of every pose (4x4, frame ``frame_id`` <- sensor) at its stamp; header at the first stamp."""
    ts = typestore(profile)
    stamps = np.asarray(stamps, dtype=np.float64)
    items = [
        pose_message(P, float(t), frame_id, profile, seq=k) for k, (P, t) in enumerate(zip(poses, stamps, strict=True))
    ]
    first = float(stamps[0]) if len(stamps) else 0.0
    return ts.types[PATH](header=header(ts, first, frame_id), poses=items)


def _g(obj: Any, name: str) -> Any:
    return obj[name] if isinstance(obj, Mapping) else getattr(obj, name)


def _matrix(position: Any, orientation: Any) -> np.ndarray:
    T = np.eye(4)
    q = [float(_g(orientation, k)) for k in ("x", "y", "z", "w")]
    T[:3, :3] = quaternion_to_matrix(np.asarray(q)) if any(q) else np.eye(3)
    T[:3, 3] = [float(_g(position, k)) for k in ("x", "y", "z")]
    return T


def poses_from_message(msg: Any, typename: str) -> list[tuple[float, str, str, np.ndarray]]:
    """(stamp, parent frame, child frame, 4x4 parent <- child) of a PoseStamped, Odometry or TFMessage."""
    typename = normalize_type(typename)
    if typename == TF_MESSAGE:
        out = []
        for tf in _g(msg, "transforms"):
            tr = _g(tf, "transform")
            T = _matrix(_g(tr, "translation"), _g(tr, "rotation"))
            hdr = _g(tf, "header")
            out.append((stamp_seconds(_g(hdr, "stamp")), str(_g(hdr, "frame_id")), str(_g(tf, "child_frame_id")), T))
        return out
    hdr = _g(msg, "header")
    stamp = stamp_seconds(_g(hdr, "stamp"))
    if typename == ODOMETRY:
        pose = _g(_g(msg, "pose"), "pose")
        child = str(_g(msg, "child_frame_id"))
    elif typename == POSE_STAMPED:
        pose, child = _g(msg, "pose"), ""
    else:
        raise ValueError(f"{typename} carries no pose (expected PoseStamped, Odometry or TFMessage)")
    return [(stamp, str(_g(hdr, "frame_id")), child, _matrix(_g(pose, "position"), _g(pose, "orientation")))]
