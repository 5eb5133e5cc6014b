"""
What the in-process DDS tests share: waiting for a condition, and a node under test with a peer.

:class:`NodeAndPeer` holds an rclpy context of its own, the node under test and a peer node
(publishers, subscriptions, clients) served by one executor spinning in a thread; ``close()``
stops the thread and tears everything down. Loopback and the domain come from ``conftest``.
"""

import threading
import time
from typing import Any, Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0) -> None:
    """Poll ``predicate`` every 10 ms; AssertionError if it is not true within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError('condition not reached in time')
        time.sleep(0.01)


class NodeAndPeer:
    """The node under test and a peer node in a context of their own, spun in a thread."""

    def __init__(self, make_node: Callable[[rclpy.Context], Any], peer_name: str) -> None:
        """Create the context, the node (``make_node(context)``) and the peer; not spun yet."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = make_node(self.context)
        self.peer = rclpy.create_node(peer_name, context=self.context)
        self.lock = threading.Lock()
        self.executor: Optional[Any] = None
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def start(self, executor: Any) -> None:
        """Serve both nodes with ``executor`` in the thread (after the peer's entities exist)."""
        self.executor = executor
        executor.add_node(self.node)
        executor.add_node(self.peer)
        self.thread.start()

    def _spin(self) -> None:
        # With a timeout: this rclpy's EventsExecutor serves nothing without one.
        while not self.stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:
                return

    def close(self) -> None:
        """Stop spinning, destroy both nodes, shut the context down."""
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5.0)
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.context)
