"""
The controller's store of desired points (q_d, dq_d, ddq_d) by stamp, ROS-free.

The points are looked up per state.

Points arrive in time order (/desired windows are published ahead, in sequence). A state stamped t
gets the point stamped t, or else the latest earlier point when it is at most ``tolerance_ns``
older; points before the latest earlier one are dropped as the states move on, so the store holds
about a window.
"""

from __future__ import annotations


class DesiredBuffer:
    """Desired points keyed by stamp [ns], in arrival order."""

    def __init__(self, tolerance_ns: int):
        self.tolerance_ns = (
            tolerance_ns  #: oldest point still used for a state without its own [ns]
        )
        self._points = {}  # stamp [ns] -> (q_d, dq_d, ddq_d); insertion order is time order

    def __len__(self) -> int:
        return len(self._points)

    def add(self, stamp: int, q_d, dq_d, ddq_d) -> None:
        """Store the desired at ``stamp`` [ns] (a later point of the same stamp replaces it)."""
        self._points[stamp] = (q_d, dq_d, ddq_d)

    def covers(self, stamp: int) -> bool:
        """Whether the point stamped exactly ``stamp`` [ns] is held."""
        return stamp in self._points

    def at(self, stamp: int):
        """
        Return (q_d, dq_d, ddq_d) for a state at ``stamp`` [ns], or None.

        Drops the points before the latest one earlier than ``stamp``.
        """
        earlier = []
        for point_stamp in self._points:
            if point_stamp >= stamp:
                break
            earlier.append(point_stamp)
        newest_earlier = earlier.pop() if earlier else None
        for old in earlier:
            del self._points[old]
        if stamp in self._points:
            return self._points[stamp]
        if newest_earlier is not None and stamp - newest_earlier <= self.tolerance_ns:
            return self._points[newest_earlier]
        return None
