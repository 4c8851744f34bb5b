"""Noticing a restarted ROS master and registering the node's topics and services again.

ROS 1 nodes talk to each other directly; the master only introduces them. rospy registers a
node once, at start-up: a master restarted later knows nothing of it, so no new publisher ever
reaches its subscribers (the node stays alive but deaf). :class:`MasterWatch` asks the master
for its pid about once a second; when a different master answers, it registers every publisher,
subscriber and service of this process again (what rospy's ``RegManager.start`` does at
start-up) and hands the current publishers of each subscribed topic to rospy, like the master's
own ``publisherUpdate`` call would.
"""

from __future__ import annotations

import time
import xmlrpc.client


class _QuickTransport(xmlrpc.client.Transport):
    """An XML-RPC transport that gives up after a second (a dead master must not block the
    node's main loop); per connection, not socket.setdefaulttimeout, which rospy's threads share."""

    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = 1.0
        return conn


class MasterWatch:
    def __init__(self, rospy, every: float = 1.0):
        import rosgraph

        self.rospy = rospy
        self.every = every
        self.uri = rosgraph.get_master_uri()
        self.pid = self._pid()
        self.next = time.monotonic() + every
        self.down = False
        self.reregistered = 0

    def _pid(self):
        try:
            proxy = xmlrpc.client.ServerProxy(self.uri, transport=_QuickTransport())
            code, _, pid = proxy.getPid("/linefollow_watch")
            return pid if code == 1 else None
        except (OSError, xmlrpc.client.Error):
            return None

    def check(self) -> None:
        """Called from the node's main loop: at most one master call per ``every`` seconds."""
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + self.every
        pid = self._pid()
        if pid is None:
            if not self.down:
                self.rospy.logwarn(f"the ROS master at {self.uri} does not answer; connections "
                                   "made so far still work, waiting for it to come back")
            self.down = True
            return
        self.down = False
        if self.pid is None:   # the first answer (on a busy machine the first call timed out)
            self.pid = pid
        elif pid != self.pid:
            self.register_again()
            self.pid = pid

    def register_again(self) -> None:
        from rospy.impl.registration import get_service_manager, get_topic_manager

        rospy = self.rospy
        master = xmlrpc.client.ServerProxy(self.uri)
        me, api = rospy.get_caller_id(), rospy.get_node_uri()
        tm, sm = get_topic_manager(), get_service_manager()
        for name, typ in tm.get_publications():
            master.registerPublisher(me, name, typ, api)
        for name, service_uri in sm.get_services():
            master.registerService(me, name, service_uri, api)
        node = xmlrpc.client.ServerProxy(api)
        for name, typ in tm.get_subscriptions():
            code, _, pubs = master.registerSubscriber(me, name, typ, api)
            if code == 1:
                node.publisherUpdate("/master", name, pubs)
        self.reregistered += 1
        rospy.logwarn(f"a new ROS master answers at {self.uri}: registered this node's topics "
                      "and services again")
