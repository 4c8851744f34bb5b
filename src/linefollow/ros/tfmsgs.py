"""TF of the simulated robot: ``odom -> base_link`` on ``/tf``, ``base_link -> camera`` on
``/tf_static`` (``tf2_msgs/TFMessage``, Debian's python3-tf2-msgs).

``base_link`` is the point on the floor midway between the wheels (the simulator's pose ``x, y,
yaw``), x forward, z up. ``camera`` sits ``forward_of_axle`` ahead of it at
``height_above_ground``, pitched down by ``pitch`` (a positive rotation about y tilts x towards
the floor); its x axis is the optical axis (a body-style frame, not the optical z-forward one).
"""

from __future__ import annotations

import math


def camera_offset(camera_cfg) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(translation, quaternion x y z w) of the camera in base_link, from CameraConfig."""
    p = camera_cfg.pitch
    return ((float(camera_cfg.forward_of_axle), 0.0, float(camera_cfg.height_above_ground)),
            (0.0, math.sin(p / 2.0), 0.0, math.cos(p / 2.0)))


class TfPublisher:
    def __init__(self, rospy, camera_cfg, odom: str, base: str, camera: str):
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage

        self.odom, self.base, self.camera = odom, base, camera
        self._TFMessage, self._TS = TFMessage, TransformStamped
        # /tf and /tf_static are global by convention: every robot's frames in one tree.
        self.pub = rospy.Publisher("/tf", TFMessage, queue_size=None, tcp_nodelay=True)
        self.static = rospy.Publisher("/tf_static", TFMessage, queue_size=None, latch=True)
        (tx, ty, tz), (qx, qy, qz, qw) = camera_offset(camera_cfg)
        st = TransformStamped()
        st.header.stamp = rospy.Time.now()
        st.header.frame_id, st.child_frame_id = base, camera
        t, r = st.transform.translation, st.transform.rotation
        t.x, t.y, t.z = tx, ty, tz
        r.x, r.y, r.z, r.w = qx, qy, qz, qw
        self.static.publish(TFMessage(transforms=[st]))

    def publish(self, odom_msg) -> None:
        """odom -> base_link, the pose and stamp of an Odometry message."""
        ts = self._TS()
        ts.header.stamp = odom_msg.header.stamp
        ts.header.frame_id, ts.child_frame_id = self.odom, self.base
        p = odom_msg.pose.pose
        t, r = ts.transform.translation, ts.transform.rotation
        t.x, t.y, t.z = p.position.x, p.position.y, p.position.z
        r.x, r.y, r.z, r.w = p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w
        self.pub.publish(self._TFMessage(transforms=[ts]))
