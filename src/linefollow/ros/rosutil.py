"""Importing rospy lazily, with one clear error line when ROS 1 is not installed."""

from __future__ import annotations

import os
import signal
import warnings

from ..errors import LinefollowError
from ..extras import ROS_HINT

INSTALL_HINT = "ROS 1 (rospy) is not installed or not visible to this Python. " + ROS_HINT


def import_rospy():
    """rospy, or a LinefollowError that says how to install it."""
    try:
        import rospy  # noqa: F401
        import geometry_msgs.msg  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise LinefollowError(f"{INSTALL_HINT} ({exc})") from exc
    warnings.filterwarnings("ignore", message=".*explicit keyword argument 'queue_size'.*")
    return rospy


def init_node(name: str, use_sim_time: bool = False, anonymous: bool = False):
    """rospy.init_node after checking the master answers (init_node would block forever)."""
    rospy = import_rospy()
    import rosgraph

    uri = rosgraph.get_master_uri()
    if not rosgraph.is_master_online(uri):
        raise LinefollowError(f"no ROS master answers at {uri} (start `roscore`, or set "
                              "ROS_MASTER_URI)")
    if use_sim_time:
        import rosgraph.masterapi

        master = rosgraph.masterapi.Master("/linefollow_setup")
        if not master.hasParam("/use_sim_time"):
            master.setParam("/use_sim_time", True)
    rospy.init_node(name, anonymous=anonymous, disable_signals=True)
    # rospy runs callbacks in its own threads: a thread that waits for the GIL waits up to the
    # switch interval (5 ms by default), which would dominate a frame's latency.
    import sys

    sys.setswitchinterval(0.0002)
    # SIGTERM (roslaunch's second request, kill) ends the node like Ctrl-C: stop and save.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    return rospy


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def param(rospy, name: str, given, default):
    """A command-line value if given, else the private parameter ``~name``, else ``default``."""
    if given is not None:
        return given
    return rospy.get_param("~" + name, default)


def ros_env_summary() -> str:
    return f"ROS_MASTER_URI={os.environ.get('ROS_MASTER_URI', '(unset)')}"
