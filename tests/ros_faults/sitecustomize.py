"""Test-only fault injection for ROS nodes started with this folder on PYTHONPATH.

LINEFOLLOW_TEST_PUB_LINK_DELAY=S: a publisher of this process counts a new subscriber's
connection S seconds after its answer to the subscriber's header (rospy counts it at once,
the subscriber's end a moment earlier): a busy machine's preempted thread, made wide."""

import os

_delay = float(os.environ.get("LINEFOLLOW_TEST_PUB_LINK_DELAY", "0") or 0)
if _delay > 0:
    import time

    import rospy.topics

    _add = rospy.topics._PublisherImpl.add_connection

    def _late_add(self, c):
        time.sleep(_delay)
        return _add(self, c)

    rospy.topics._PublisherImpl.add_connection = _late_add
