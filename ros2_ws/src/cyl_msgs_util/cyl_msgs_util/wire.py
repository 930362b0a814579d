"""
Fast CDR codec of the graph's fixed-shape messages: bytes in and out, no Python message objects.

A shape is a message type with its strings and sequence lengths fixed: a 3-joint JointState of one
run (frame_id) with names joint1..3 is one shape for states (3 positions, velocities, efforts) and
another for commands (3 efforts). ``Shape`` walks the type's definition (rosidl's field types,
recursively) once and compiles it into one ``struct.Struct``: the strings, counts and the 4-byte
encapsulation header (little-endian CDR) become constant segments, alignment gaps become pad
bytes (written as zeros, ignored when read: rmw's own serializer leaves them undefined), and every
number (stamps, doubles) is a value. Encoding is one ``pack``; decoding one ``unpack`` and a check
that the constant segments match. Bytes of another shape (other names, order, lengths, run) do not
decode (None): the caller deserialises them in full and handles them as before.
"""

from __future__ import annotations

import functools
import struct

from .interface import NS_PER_S

ENCAPSULATION = b'\x00\x01\x00\x00'  #: CDR, little-endian, no options
_NUMBERS = {  # rosidl type: struct code (sizes are their alignments)
    'boolean': '?',
    'octet': 'B',
    'uint8': 'B',
    'int8': 'b',
    'uint16': 'H',
    'int16': 'h',
    'uint32': 'I',
    'int32': 'i',
    'uint64': 'Q',
    'int64': 'q',
    'float': 'f',
    'double': 'd',
}


class Shape:
    """
    The compiled CDR layout of ``example``'s type with ``example``'s strings and lengths.

    ``size`` is the serialized length [bytes]; ``values`` is the number of numeric fields, in the
    order of the definition (depth first), which ``pack`` takes and ``unpack`` returns.
    """

    def __init__(self, example):
        self._format, self._offset = ['<4s'], 0
        self._constants = {0: ENCAPSULATION}  # struct item index -> bytes
        self._items = 1
        self._walk(example)
        self.struct = struct.Struct(''.join(self._format))
        self.size = self.struct.size
        self.values = self._items - len(self._constants)
        self._value_items = [i for i in range(self._items) if i not in self._constants]
        self._template = [self._constants.get(i) for i in range(self._items)]
        self._checks = list(self._constants.items())

    def _align(self, size: int) -> None:
        gap = -self._offset % size
        if gap:
            self._format.append(f'{gap}x')
            self._offset += gap

    def _number(self, code: str) -> None:
        size = struct.calcsize(code)
        self._align(size)
        self._format.append(code)
        self._offset += size
        self._items += 1

    def _constant(self, data: bytes) -> None:
        self._format.append(f'{len(data)}s')
        self._constants[self._items] = data
        self._offset += len(data)
        self._items += 1

    def _string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        self._align(4)
        self._constant(struct.pack('<I', len(data)) + data)

    def _walk(self, message) -> None:
        for field, kind in message.get_fields_and_field_types().items():
            value = getattr(message, field)
            if kind in _NUMBERS:
                self._number(_NUMBERS[kind])
            elif kind == 'string':
                self._string(value)
            elif kind.startswith('sequence<') and kind.endswith('>'):
                element = kind[len('sequence<'):-1]
                self._align(4)
                self._constant(struct.pack('<I', len(value)))
                for item in value:
                    if element in _NUMBERS:
                        self._number(_NUMBERS[element])
                    elif element == 'string':
                        self._string(item)
                    else:
                        self._walk(item)
            elif '/' in kind:
                self._walk(value)
            else:
                raise TypeError(f'no CDR layout for field {field!r} of type {kind!r}')

    def pack(self, values) -> bytes:
        """Return the serialized message with ``values`` (``self.values`` numbers)."""
        items = self._template.copy()
        for index, value in zip(self._value_items, values):
            items[index] = value
        return self.struct.pack(*items)

    def unpack(self, data: bytes) -> list | None:
        """
        Return the numbers of serialized ``data`` of this shape; None for another shape.

        Bytes past the shape's size are ignored (``serialize_message`` returns its buffer's size
        estimate as the length); a longer sequence or string changes a constant and is refused.
        """
        if len(data) < self.size:
            return None
        items = self.struct.unpack_from(data)
        for index, constant in self._checks:
            if items[index] != constant:
                return None
        return [items[i] for i in self._value_items]


def split_stamp(ns: int) -> tuple[int, int]:
    """Return (sec, nanosec) of a stamp [ns]."""
    return ns // NS_PER_S, ns % NS_PER_S


class JointStateCodec:
    """
    Encode and decode the 3-joint JointStates of one run without message objects.

    ``lengths``: the numbers of positions, velocities and efforts ((3, 3, 3) for states, (0, 0, 3)
    for commands). ``decode`` returns (stamp [ns], position, velocity, effort) as lists, or None
    for bytes of any other shape (including joints in another order and another run's id).
    """

    def __init__(self, run_id: str, names, lengths=(3, 3, 3)):
        from sensor_msgs.msg import JointState

        example = JointState(
            name=list(names),
            position=[0.0] * lengths[0],
            velocity=[0.0] * lengths[1],
            effort=[0.0] * lengths[2],
        )
        example.header.frame_id = run_id
        self.shape = Shape(example)
        self._ends = (2 + lengths[0], 2 + lengths[0] + lengths[1])

    def encode(self, stamp: int, position=(), velocity=(), effort=()) -> bytes:
        """Return the serialized JointState stamped ``stamp`` [ns]."""
        return self.shape.pack([*split_stamp(stamp), *position, *velocity, *effort])

    def decode(self, data: bytes):
        """Return (stamp [ns], position, velocity, effort) of ``data``, None for another shape."""
        values = self.shape.unpack(data)
        if values is None:
            return None
        first, second = self._ends
        return (
            values[0] * NS_PER_S + values[1],
            values[2:first],
            values[first:second],
            values[second:],
        )


class ClockCodec:
    """Encode rosgraph_msgs/Clock without message objects."""

    def __init__(self):
        from rosgraph_msgs.msg import Clock

        self.shape = Shape(Clock())

    def encode(self, stamp: int) -> bytes:
        """Return the serialized Clock at ``stamp`` [ns]."""
        return self.shape.pack(split_stamp(stamp))


class DesiredWindowCodec:
    """
    Encode and decode the /desired windows of one run (trajectory_msgs/JointTrajectory).

    A window holds one point per control tick, each with positions, velocities and accelerations
    of joint1..3, no efforts, and its time from the window's stamp. A layout is compiled per
    number of points and kept for the process (a run has two or three: full windows and the
    last; at most 16 are kept). ``decode`` returns the points as (stamp [ns], q_d, dq_d, ddq_d)
    with numpy arrays, None for another shape.
    """

    POINT_VALUES = 11  #: 3 positions, 3 velocities, 3 accelerations, time_from_start sec, nanosec

    def __init__(self, run_id: str, names):
        self.run_id, self.names = run_id, tuple(names)
        self._count_at = self._shape(0).size - 4  # where the number of points is

    def _shape(self, points: int) -> Shape:
        return window_shape(self.run_id, self.names, points)

    def encode(self, start: int, period: int, samples) -> bytes:
        """
        Return the serialized window stamped ``start`` [ns], one point per ``period`` [ns].

        ``samples``: (q_d, dq_d, ddq_d) per point.
        """
        values = [*split_stamp(start)]
        for index, (q_d, dq_d, ddq_d) in enumerate(samples):
            values += [*q_d, *dq_d, *ddq_d, *split_stamp(index * period)]
        return self._shape(len(samples)).pack(values)

    def decode(self, data: bytes):
        """Return the window's points [(stamp, q_d, dq_d, ddq_d)], None for another shape."""
        if len(data) < self._count_at + 4:
            return None
        (points,) = struct.unpack_from('<I', data, self._count_at)
        if len(data) < self._count_at + 4 + 80 * points:  # a count no window of data can hold
            return None
        values = self._shape(points).unpack(data)
        if values is None:
            return None
        import numpy as np

        start = values[0] * NS_PER_S + values[1]
        table = np.array(values[2:], dtype=float).reshape(points, self.POINT_VALUES)
        stamps = start + table[:, 9].astype(np.int64) * NS_PER_S + table[:, 10].astype(np.int64)
        return [
            (int(stamp), row[0:3], row[3:6], row[6:9]) for stamp, row in zip(stamps, table)
        ]


@functools.lru_cache(maxsize=16)
def window_shape(run_id: str, names: tuple, points: int) -> Shape:
    """Return the layout of a /desired window of ``points`` points, compiled once per process."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    example = JointTrajectory(joint_names=list(names))
    example.header.frame_id = run_id
    example.points = [
        JointTrajectoryPoint(positions=[0.0] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3)
        for _ in range(points)
    ]
    return Shape(example)
