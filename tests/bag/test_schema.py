"""ros2msg schemas built from the ament prefix agree with rosbags' Jazzy type store."""

import pytest
from rosbags.typesys import Stores, get_typestore

from caster_bench.bag import schema
from tests.bag._helpers import assert_matches_typestore

BENCH_TYPES = [
    'sensor_msgs/msg/Imu', 'sensor_msgs/msg/JointState', 'std_msgs/msg/Float64',
    'std_msgs/msg/Bool', 'std_msgs/msg/Float64MultiArray', 'rosgraph_msgs/msg/Clock',
    'diagnostic_msgs/msg/DiagnosticArray', 'rcl_interfaces/msg/Log',
    'rcl_interfaces/msg/ParameterEvent',
]

TS = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize('type_name', BENCH_TYPES)
def test_schema_text_matches_jazzy_typestore(type_name):
    text = schema.full_text(type_name)
    assert_matches_typestore(text, type_name)
    # every dependency is there, once (rosbag2's "MSG: pkg/Type" blocks)
    blocks = [ln[5:] for ln in text.splitlines() if ln.startswith('MSG: ')]
    assert len(blocks) == len(set(blocks))
    deps = set()

    def walk(t):
        for _, (kind, sub) in TS.fielddefs[t][1]:
            for n in ([sub] if kind.name == 'NAME' else
                      [sub[0][1]] if (kind.name in ('ARRAY', 'SEQUENCE')
                                      and sub[0][0].name == 'NAME')
                      else []):
                if n not in deps:
                    deps.add(n)
                    walk(n)
    walk(type_name)
    assert {schema.short_name(d) for d in deps} == set(blocks)
    assert (schema.DELIMITER + 'MSG: ') in text or not deps


@pytest.mark.parametrize('type_name', BENCH_TYPES)
def test_type_hash_matches_typestore(type_name):
    assert schema.type_hash(type_name) == TS.hash_rihs01(type_name)


def test_imu_schema_layout():
    text = schema.full_text('sensor_msgs/msg/Imu')
    assert text.startswith(schema.MessageDefinitions().msg_text('sensor_msgs/msg/Imu'))
    order = [ln for ln in text.splitlines() if ln.startswith('MSG: ')]
    # depth first, the dependencies of each file in sorted order (rosbag2 keeps them in a
    # std::set): Quaternion, Vector3, Header, then Header's Time
    assert order == ['MSG: geometry_msgs/Quaternion', 'MSG: geometry_msgs/Vector3',
                     'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert ('=' * 80 + '\nMSG: std_msgs/Header\n') in text


def test_a_wrong_schema_is_detected():
    """The comparison above can fail: a definition with a changed field does."""
    text = schema.full_text('sensor_msgs/msg/Imu').replace('float64 y', 'float32 y', 1)
    with pytest.raises(AssertionError):
        assert_matches_typestore(text, 'sensor_msgs/msg/Imu')


def test_unknown_type_is_a_clear_error():
    with pytest.raises(schema.SchemaError, match='no_such_pkg'):
        schema.full_text('no_such_pkg/msg/Nothing')
    with pytest.raises(schema.SchemaError, match='not of the form'):
        schema.full_text('not a type')
