"""The ready Foxglove layout for a recording or the live view (``docs/foxglove-layout.json``).

Built with foxglove-sdk's own layout types (:mod:`foxglove.layouts`), so the JSON is what
Foxglove imports (*Layouts > Import from file*):

* a 3D panel following ``base_link`` in the ``odom`` frame: the robot's frames (``/tf``,
  ``/tf_static``), the scan (``/scan``), the 3D sweeps (``/points``), the sonar cones
  (``/sonar/cones``), the EKF pose with its covariance (``/odometry/filtered``), odometry
  alone (``/odom``) and the simulator's truth (``/ground_truth``);
* plots of the heading (EKF, odometry, compass, truth; degrees) and of the compass variance
  r33 the EKF used (eq. (13); ``/compass.orientation_covariance[8]``, rad^2);
* the omni camera's image (``/omni/image/compressed``);
* a map of the GPS fixes (``/fix``).

``python -m mssr.record.layout > docs/foxglove-layout.json`` writes the file; a test keeps it
equal to :func:`foxglove_layout`.

:func:`navigation_layout` (``docs/foxglove-navigation.json``, ``python -m
mssr.record.layout --navigation``) is the navigation view: a 3D panel in the ``map``
frame with the occupancy grid (``/map``), the global plan (``/plan``), the object
boundaries (``/obstacles``), the scan, the sweeps and the sonar cones around the EKF pose
and the truth, and a top-down 2D view of the same.
"""

from __future__ import annotations

import json
import sys
from typing import Literal

__all__ = ["foxglove_layout", "navigation_layout"]


def foxglove_layout() -> str:
    """The layout as JSON text (indented, one trailing newline)."""
    import foxglove.layouts as fl

    def heading(topic: str, label: str, color: str) -> fl.PlotSeries:
        return fl.PlotSeries(value=f"{topic}.@rpy.yaw.@degrees", label=label, color=color,
                             timestamp_method="headerStamp")

    three_d = fl.ThreeDeePanel(
        title="robot: scan, sweeps, sonars, EKF pose",
        config=fl.ThreeDeeConfig(
            follow_tf="base_link", fixed_frame="odom", follow_mode="follow-position",
            camera_state=fl.ThreeDeeCameraState(distance=12.0, perspective=False, phi=0.0,
                                                theta_offset=0.0),
            layers={"grid": fl.BaseRendererGridLayerSettings(
                instance_id="grid", layer_id="foxglove.Grid", frame_id="odom", size=20.0,
                divisions=20, color="#ffffff33")},
            topics={
                "/scan": fl.BaseRendererLaserScanTopicSettings(
                    visible=True, point_size=4.0, color_mode="flat", flat_color="#ff4040ff",
                    decay_time=0.0),
                "/points": fl.BaseRendererPointCloudTopicSettings(
                    visible=True, point_size=2.0, color_mode="colormap", color_field="z",
                    color_map="turbo", decay_time=0.0),
                "/sonar/cones": fl.BaseRendererRosMarkerTopicSettings(visible=True),
                "/odometry/filtered": fl.BaseRendererPoseTopicSettings(
                    visible=True, type="arrow", color="#40a0ffff", show_covariance=True,
                    covariance_color="#40a0ff40"),
                "/odom": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow",
                                                          color="#ffb000ff"),
                "/ground_truth": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow",
                                                                  color="#40ff40ff"),
            },
        ),
    )
    heading_plot = fl.PlotPanel(
        title="heading, deg",
        config=fl.PlotConfig(paths=[
            heading("/odometry/filtered.pose.pose.orientation", "EKF", "#40a0ff"),
            heading("/odom.pose.pose.orientation", "odometry", "#ffb000"),
            heading("/compass.orientation", "compass", "#ff4040"),
            heading("/ground_truth.pose.pose.orientation", "truth", "#40ff40"),
        ], show_legend=True, legend_display="top"),
    )
    r33_plot = fl.PlotPanel(
        title="r33 (compass variance used by the EKF), rad^2",
        config=fl.PlotConfig(paths=[fl.PlotSeries(
            value="/compass.orientation_covariance[8]", label="r33", color="#ff4040",
            timestamp_method="headerStamp")], show_legend=True, legend_display="top"),
    )
    image = fl.ImagePanel(
        title="omni camera",
        config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic="/omni/image/compressed")),
    )
    gps_map = fl.MapPanel(
        title="GPS fixes",
        config=fl.MapConfig(follow_topic="/fix", layer="map", zoom_level=18,
                            topic_colors={"/fix": "#ff4040"}),
    )
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=heading_plot),
            fl.SplitItem(content=r33_plot),
            fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
                fl.SplitItem(content=image), fl.SplitItem(content=gps_map)])),
        ])),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def navigation_layout() -> str:
    """The navigation layout as JSON text (indented, one trailing newline)."""
    import foxglove.layouts as fl

    def view(title: str, distance: float, perspective: bool,
             follow: Literal["follow-position", "follow-none"]) -> fl.ThreeDeePanel:
        return fl.ThreeDeePanel(
            title=title,
            config=fl.ThreeDeeConfig(
                follow_tf="base_link", fixed_frame="map", follow_mode=follow,
                camera_state=fl.ThreeDeeCameraState(distance=distance, perspective=perspective,
                                                    phi=0.0 if not perspective else 45.0,
                                                    theta_offset=0.0),
                layers={"grid": fl.BaseRendererGridLayerSettings(
                    instance_id="grid", layer_id="foxglove.Grid", frame_id="map", size=20.0,
                    divisions=20, color="#ffffff22")},
                topics={
                    "/map": fl.BaseRendererRosOccupancyGridTopicSettings(
                        visible=True, color_mode="map", alpha=0.8, draw_behind=True),
                    "/plan": fl.BaseRendererPosesTopicSettings(
                        visible=True, type="line", line_width=0.05),
                    "/obstacles": fl.BaseRendererRosMarkerTopicSettings(visible=True),
                    "/scan": fl.BaseRendererLaserScanTopicSettings(
                        visible=True, point_size=3.0, color_mode="flat",
                        flat_color="#ff4040ff", decay_time=0.0),
                    "/points": fl.BaseRendererPointCloudTopicSettings(
                        visible=True, point_size=2.0, color_mode="colormap", color_field="z",
                        color_map="turbo", decay_time=0.0),
                    "/sonar/cones": fl.BaseRendererRosMarkerTopicSettings(visible=True),
                    "/odometry/filtered": fl.BaseRendererPoseTopicSettings(
                        visible=True, type="arrow", color="#40a0ffff", show_covariance=True,
                        covariance_color="#40a0ff40"),
                    "/ground_truth": fl.BaseRendererPoseTopicSettings(
                        visible=True, type="arrow", color="#40ff40ff"),
                },
            ),
        )

    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=view(
            "navigation: map, plan, obstacles (3D)", 10.0, True, "follow-position")),
        fl.SplitItem(proportion=2, content=view(
            "navigation: top-down", 14.0, False, "follow-none")),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Print the layout (``python -m mssr.record.layout [--navigation]``)."""
    args = sys.argv[1:] if argv is None else argv
    sys.stdout.write(navigation_layout() if "--navigation" in args else foxglove_layout())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
