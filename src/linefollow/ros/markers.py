"""``--markers``: the track line and the driven path as ``visualization_msgs/MarkerArray`` (rviz).

Published on ``markers`` (relative: ``/robot1/markers`` in a namespace), latched, in the frame
``odom`` (with the node's namespace as prefix, like ``ros sim``'s TF). The track line is the
track's centreline, sent once; the driven path is the robot's position from ``odom``
(``nav_msgs/Odometry``), sent again at most every ``every`` seconds. The path keeps the last
``keep`` points, so a long run does not grow without bound.
"""

from __future__ import annotations

import threading
import time


class MarkerPublisher:
    def __init__(self, rospy, track, prefix: str = "", odom_topic: str = "odom",
                 every: float = 0.5, keep: int = 20000):
        from geometry_msgs.msg import Point
        from nav_msgs.msg import Odometry
        from visualization_msgs.msg import Marker, MarkerArray

        self.rospy, self.Marker, self.MarkerArray, self.Point = rospy, Marker, MarkerArray, Point
        self.frame = prefix + "odom"
        self.every, self.keep = every, keep
        self.path: list = []
        self.lock = threading.Lock()
        self._sent = 0.0
        self.pub = rospy.Publisher("markers", MarkerArray, queue_size=1, latch=True)
        pts = track.line.points[::5]   # 5 cm apart: smooth enough on screen
        self.track_marker = self._strip(0, "track", [(float(x), float(y)) for x, y in pts] +
                                        [(float(pts[0][0]), float(pts[0][1]))],
                                        (0.1, 0.1, 0.1), 0.02)
        self.pub.publish(MarkerArray(markers=[self.track_marker]))
        self.sub = rospy.Subscriber(odom_topic, Odometry, self._on_odom, queue_size=10)

    def _strip(self, mid: int, ns: str, xy, rgb, width: float):
        m = self.Marker()
        m.header.frame_id = self.frame
        m.header.stamp = self.rospy.Time(0)
        m.ns, m.id, m.type, m.action = ns, mid, self.Marker.LINE_STRIP, self.Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = width
        m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 1.0)
        m.points = [self.Point(x=x, y=y, z=0.001) for x, y in xy]
        return m

    def _on_odom(self, msg) -> None:
        p = msg.pose.pose.position
        with self.lock:
            self.path.append((float(p.x), float(p.y)))
            del self.path[:-self.keep]
            now = time.monotonic()
            if now - self._sent < self.every or len(self.path) < 2:
                return
            self._sent = now
            path = self._strip(1, "path", list(self.path), (0.9, 0.2, 0.1), 0.01)
        self.pub.publish(self.MarkerArray(markers=[self.track_marker, path]))
