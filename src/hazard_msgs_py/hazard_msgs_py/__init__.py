"""Interface contract of hazard-guidance: names, frames, QoS profiles and message codecs.

The package is split so that importing it stays cheap and side-effect free:

- :mod:`hazard_msgs_py.names`: topic names, frame ids, message type names, health modes
  (pure Python).
- :mod:`hazard_msgs_py.qos`: QoS profiles (imports ``rclpy.qos``; never calls ``rclpy.init()``).
- :mod:`hazard_msgs_py.codecs`: numpy <-> message conversion (imports the message packages
  only; works without ``rclpy.init()``).
- :mod:`hazard_msgs_py.validate`: what a node accepts from its subscriptions (decoded message
  or a rejection reason; no ``rclpy``).
- :mod:`hazard_msgs_py.node_status`: a node's counts of rejected messages as its own
  ``/diagnostics`` status (no ``rclpy``).
- :mod:`hazard_msgs_py.exceptions`: the package's exception hierarchy.

Importing this package itself imports neither ``rclpy`` nor any message package.
"""

from __future__ import annotations

from hazard_msgs_py.exceptions import CodecError, HazardMsgsError, InvalidNameError

__all__ = ["CodecError", "HazardMsgsError", "InvalidNameError"]
__version__ = "0.1.0"
