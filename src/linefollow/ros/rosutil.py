"""Importing rospy lazily, with one clear error line when ROS 1 is not installed."""

from __future__ import annotations

import os
import warnings

from linefollow.common import signals
from linefollow.common.errors import LinefollowError
from linefollow.common.extras import ROS_HINT

INSTALL_HINT = "ROS 1 (rospy) is not installed or not visible to this Python. " + ROS_HINT


def import_rospy():
    """rospy, or a LinefollowError that says how to install it."""
    try:
        import geometry_msgs.msg  # noqa: F401
        import rospy  # noqa: F401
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
    try:
        rospy.init_node(name, anonymous=anonymous, disable_signals=True)
    except BaseException:   # a signal in the middle of it: unregister what it registered
        shut_down(rospy)
        raise
    # rospy runs callbacks in its own threads: a thread that waits for the GIL waits up to the
    # switch interval (5 ms by default), which would dominate a frame's latency.
    import sys

    sys.setswitchinterval(0.0002)
    # SIGTERM (roslaunch's second request) and SIGHUP end a node like Ctrl-C: it stops the
    # robot and closes its files; rospy's own handlers are off (disable_signals)
    signals.stop_like_ctrl_c(keep_handled=False)
    return rospy


def frame_prefix(rospy) -> str:
    """``robot1/`` for a node in namespace /robot1 (TF frames of several robots in one tree)."""
    ns = rospy.get_namespace().strip("/")
    return ns + "/" if ns else ""


def shut_down(rospy) -> None:
    """End the node: its private parameters deleted, its topics and services unregistered.

    A stop signal raises KeyboardInterrupt wherever the main thread is, also inside a call to
    the master; that leaves rospy's shared connection to the master holding an unread answer
    (xmlrpc.client closes it on an Exception only), and rospy's clean-up call on that
    connection then fails: the master would list the dead node's topics. So the connections
    are closed first, and the calls below open new ones."""
    cache = getattr(getattr(rospy, "core", None), "_xmlrpc_cache", {})   # rospy's, by URI
    for proxy in list(cache.values()):
        proxy("close")()
    forget_private_params(rospy)
    rospy.signal_shutdown("done")


def forget_private_params(rospy, argv=None) -> None:
    """Delete the private parameters this node's command line set (``_name:=value``): rospy
    puts them on the master, where a bad one would otherwise break every later start."""
    import sys

    for a in argv if argv is not None else sys.argv[1:]:
        if a.startswith("_") and ":=" in a and not a.startswith("__"):
            try:
                rospy.delete_param("~" + a[1:].split(":=", 1)[0])
            except Exception:  # already gone, or the master is down: nothing left to clean
                pass


def param(rospy, name: str, given, default):
    """A command-line value if given, else the private parameter ``~name``, else ``default``."""
    if given is not None:
        return given
    return rospy.get_param("~" + name, default)


def ros_env_summary() -> str:
    return f"ROS_MASTER_URI={os.environ.get('ROS_MASTER_URI', '(unset)')}"
