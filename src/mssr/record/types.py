"""The ROS 2 message types of a recording: rosbags' typestore, our one documented type, the
topics and frames.

Messages are standard ROS 2 Humble types from :mod:`rosbags.typesys` (pure Python, no ROS
installation). The landmark bearings have no standard type, so they use one documented here,
``mssr_msgs/msg/LandmarkBearingArray`` (:data:`MSSR_MSG_DEFINITIONS`); its full definition is
written into every recording's schema record, so ROS 2 tools, rosbags and Foxglove decode it
without a package.

Frames (REP-105): ``odom`` (the world frame the EKF and odometry integrate in; the robot's
start pose is given in it) -> ``base_link`` -> the sensors (``laser``, ``gps``, ``compass``,
``sonar_<n>``, ``omni``), their mounting poses on ``/tf_static``.
"""

from __future__ import annotations

import functools
from typing import Any, Final

__all__ = [
    "BASE_FRAME",
    "MAP_FRAME",
    "MSSR_MSG_DEFINITIONS",
    "ODOM_FRAME",
    "TOPIC_TYPES",
    "msgdef",
    "sonar_topic",
    "typestore",
]

#: the world frame of the EKF and the odometry (REP-105 ``odom``)
ODOM_FRAME: Final = "odom"
#: the frame of the occupancy map and the plan (REP-105 ``map``)
MAP_FRAME: Final = "map"
#: the robot's body frame
BASE_FRAME: Final = "base_link"

#: our one non-standard message (documented in docs/recording.md)
MSSR_MSG_DEFINITIONS: Final[dict[str, str]] = {
    "mssr_msgs/msg/LandmarkBearing": (
        "# One landmark seen in the omnidirectional camera's panorama.\n"
        "string label      # the key of the matching colour range\n"
        "float64 bearing   # robot-frame bearing, rad, counter-clockwise, 0 = forward\n"
        "float64 variance  # variance of the bearing, rad^2\n"
        "float64 column    # fractional panorama column of the blob's centre, px\n"
        "float64 row       # fractional panorama row of the blob's centre, px\n"
        "int32 width       # blob width, px\n"
        "int32 area        # blob area, px\n"
    ),
    "mssr_msgs/msg/LandmarkBearingArray": (
        "# Every landmark detected in one camera frame.\n"
        "std_msgs/Header header\n"
        "mssr_msgs/LandmarkBearing[] bearings\n"
    ),
}

#: topic (or topic prefix for the sonars) -> ROS 2 type
TOPIC_TYPES: Final[dict[str, str]] = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/odom": "nav_msgs/msg/Odometry",
    "/odometry/filtered": "nav_msgs/msg/Odometry",
    "/ground_truth": "nav_msgs/msg/Odometry",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/points": "sensor_msgs/msg/PointCloud2",
    "/sonar/": "sensor_msgs/msg/Range",
    "/sonar/cones": "visualization_msgs/msg/MarkerArray",
    "/compass": "sensor_msgs/msg/Imu",
    "/fix": "sensor_msgs/msg/NavSatFix",
    "/omni/image/compressed": "sensor_msgs/msg/CompressedImage",
    "/omni/bearings": "mssr_msgs/msg/LandmarkBearingArray",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/plan": "nav_msgs/msg/Path",
    "/obstacles": "visualization_msgs/msg/MarkerArray",
}


def sonar_topic(index: int) -> str:
    """The topic of sonar ``index`` (0-based): ``/sonar/<index>``."""
    return f"/sonar/{int(index)}"


@functools.cache
def typestore(distro: str = "humble") -> Any:
    """rosbags' ROS 2 typestore of ``distro`` (``"humble"``, the recordings' layouts, or
    ``"jazzy"``) with ``mssr_msgs`` registered (built once per distro)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    stores = {"humble": Stores.ROS2_HUMBLE, "jazzy": Stores.ROS2_JAZZY}
    if distro not in stores:
        from mssr.errors import ConfigurationError

        raise ConfigurationError(f"distro must be one of {sorted(stores)}, got {distro!r}")
    ts = get_typestore(stores[distro])
    types: dict[str, Any] = {}
    for name, text in MSSR_MSG_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


@functools.cache
def msgdef(msgtype: str) -> bytes:
    """The ``ros2msg`` schema text of ``msgtype`` (the .msg with its dependencies after
    ``====`` lines, as rosbag2 writes it), UTF-8."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text).encode()
