"""
Check the fast CDR codec against rclpy's and rosbags' serializers.

Bytes identical to rosbags' (zero padding, exact length), read back by rclpy's deserializer, and
decoding of rclpy's own bytes (undefined padding, trailing bytes) equal to full deserialisation;
every other shape decodes to None.
"""

import struct

from conftest import wire_cdr
from cyl_msgs_util.conversions import (
    clock_msg,
    desired_points,
    desired_window_msg,
    joint_state_msg,
)
from cyl_msgs_util.interface import JOINT_NAMES
from cyl_msgs_util.wire import (
    ClockCodec,
    DesiredWindowCodec,
    JointStateCodec,
    Shape,
    window_shape,
)
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory


doubles = st.floats(allow_nan=False, width=64)
triples = st.lists(doubles, min_size=3, max_size=3)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
run_ids = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=20)


def bits(values):
    """Return the doubles' bit patterns (so -0.0 and 0.0 differ)."""
    return [struct.pack('<d', value) for value in values]


@settings(max_examples=200, deadline=None)
@given(stamps, triples, triples, triples, run_ids, st.booleans())
def test_encoded_bytes_are_rosbags_bytes_and_read_back_by_rclpy(
    stamp, position, velocity, effort, run_id, command
):
    if command:
        position = velocity = []
    codec = JointStateCodec(run_id, JOINT_NAMES, (len(position), len(velocity), 3))
    encoded = codec.encode(stamp, position, velocity, effort)
    message = joint_state_msg(stamp, position, velocity, effort, run_id)
    assert encoded == wire_cdr(message)
    back = deserialize_message(encoded, JointState)
    assert back.header == message.header and list(back.name) == list(JOINT_NAMES)
    assert bits(back.position) == bits(position) and bits(back.effort) == bits(effort)
    decoded = codec.decode(serialize_message(message))  # rclpy's bytes: padding undefined
    assert decoded[0] == stamp
    expected = [bits(position), bits(velocity), bits(effort)]
    assert [bits(values) for values in decoded[1:]] == expected


@settings(max_examples=100, deadline=None)
@given(
    stamps,
    st.one_of(st.permutations(JOINT_NAMES), st.lists(st.sampled_from(JOINT_NAMES + ('x',)))),
    st.lists(doubles, max_size=4),
    run_ids,
)
def test_any_other_shape_does_not_decode(stamp, names, effort, run_id):
    codec = JointStateCodec('run', JOINT_NAMES, (0, 0, 3))
    message = joint_state_msg(stamp, effort=effort, run_id=run_id)
    message.name = list(names)
    same_shape = list(names) == list(JOINT_NAMES) and len(effort) == 3 and run_id == 'run'
    decoded = codec.decode(wire_cdr(message))
    assert (decoded is not None) == same_shape
    if same_shape:
        assert decoded == (stamp, [], [], effort)


def test_clock_bytes_and_short_or_foreign_bytes():
    assert ClockCodec().encode(12_000_000_345) == wire_cdr(clock_msg(12_000_000_345))
    codec = JointStateCodec('', JOINT_NAMES)
    encoded = codec.encode(5, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    assert codec.decode(encoded[:-1]) is None and codec.decode(b'') is None
    assert codec.decode(b'\x00\x00' + encoded[2:]) is None  # big-endian CDR: another shape


def test_a_type_with_fields_the_codec_cannot_lay_out_is_refused_at_compile_time():
    Shape(JointTrajectory())  # nested messages, sequences of them: laid out
    with pytest.raises(TypeError, match='no CDR layout'):
        Shape(type('Odd', (), {
            'get_fields_and_field_types': staticmethod(lambda: {'w': 'wstring'}), 'w': ''})())


@settings(max_examples=60, deadline=None)
@given(stamps, st.integers(1, 10**7), st.lists(st.tuples(triples, triples, triples), max_size=12),
       run_ids)
def test_desired_windows_are_rosbags_bytes_and_decode_as_deserialised(start, period, points,
                                                                      run_id):
    samples = [tuple(np.array(values) for values in point) for point in points]
    codec = DesiredWindowCodec(run_id, JOINT_NAMES)
    message = desired_window_msg(start, period, samples, run_id)
    assert codec.encode(start, period, samples) == wire_cdr(message)
    decoded = codec.decode(serialize_message(message))
    expected = list(desired_points(message))
    assert [point[0] for point in decoded] == [point[0] for point in expected]
    assert [bits(np.concatenate(point[1:])) for point in decoded] == [
        bits(np.concatenate(point[1:])) for point in expected]
    assert DesiredWindowCodec(run_id + 'x', JOINT_NAMES).decode(wire_cdr(message)) is None
    reordered = desired_window_msg(start, period, samples, run_id)
    reordered.joint_names = ['joint2', 'joint1', 'joint3']
    assert codec.decode(wire_cdr(reordered)) is None


def test_a_desired_window_whose_count_its_bytes_cannot_hold_is_refused_before_compiling():
    codec = DesiredWindowCodec('', JOINT_NAMES)
    data = bytearray(codec.encode(0, 1, [(np.zeros(3),) * 3]))
    compiled = window_shape.cache_info().misses
    data[codec._count_at:codec._count_at + 4] = struct.pack('<I', 2**31)
    assert codec.decode(bytes(data)) is None and window_shape.cache_info().misses == compiled
