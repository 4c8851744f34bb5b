"""Test-only fault injection for ROS nodes started with this folder on PYTHONPATH.

LINEFOLLOW_TEST_PUB_LINK_DELAY=S: a publisher of this process counts a new subscriber's
connection S seconds after its answer to the subscriber's header (rospy counts it at once,
the subscriber's end a moment earlier): a busy machine's preempted thread, made wide.
The other faults are described where they are made, below."""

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

# LINEFOLLOW_TEST_INTERRUPT_AT=METHOD: the main thread's first XML-RPC call of METHOD raises
# KeyboardInterrupt once its request is sent and before its answer is read, as a stop signal
# landing there does (the answer stays unread on rospy's shared connection to the master).
_method = os.environ.get("LINEFOLLOW_TEST_INTERRUPT_AT", "")
if _method:
    import threading
    import xmlrpc.client

    _send = xmlrpc.client.Transport.send_request
    _tag = f"<methodName>{_method}</methodName>".encode()
    _armed = [True]

    def _interrupted_send(self, host, handler, request_body, debug):
        conn = _send(self, host, handler, request_body, debug)
        if _armed[0] and _tag in request_body and threading.current_thread() is \
                threading.main_thread():
            _armed[0] = False
            raise KeyboardInterrupt
        return conn

    xmlrpc.client.Transport.send_request = _interrupted_send

# LINEFOLLOW_TEST_LOSE_INTERRUPT=1: the KeyboardInterrupt of the first stop signal is lost, as
# one raised while a finalizer (__del__) runs is, or inside a library's bare except.
if os.environ.get("LINEFOLLOW_TEST_LOSE_INTERRUPT"):
    import signal

    _set = signal.signal
    _lost = [False]

    def _losing(handler):
        def lose_first(signum, frame):
            try:
                handler(signum, frame)
            except KeyboardInterrupt:
                if _lost[0]:
                    raise
                _lost[0] = True
        return lose_first

    def _signal(sig, handler):
        if callable(handler) and getattr(handler, "__module__", "") == "linefollow.common.signals":
            handler = _losing(handler)
        return _set(sig, handler)

    signal.signal = _signal
