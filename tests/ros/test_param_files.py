"""A node's start values (--params-file, -p) checked as rcl types them, and runtime names.

rcl keeps an earlier value where a later one has another type and keeps misspelt names as
undeclared overrides, both without a word; caster_sim.ros.param_files refuses them with
one line. No DDS: the checks are plain functions, and the one node below is not spun.
"""

from __future__ import annotations

import pytest
import rclpy
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter

from caster_sim.ros import param_files as pf
from caster_sim.ros.sim_params import declarations as sim_declarations

SIM = {d.name: d.descriptor for d in sim_declarations()}

# (YAML value as written, value, type as rcl's parser types it)
TYPED = [
    ('1', 1, 'int'), ('-3', -3, 'int'), ('0x10', 16, 'int'), ('1.0', 1.0, 'double'),
    ('1e3', 1000.0, 'double'), ('.5', 0.5, 'double'), ('-2.5e-3', -2.5e-3, 'double'),
    ('.inf', float('inf'), 'double'), ('-.inf', float('-inf'), 'double'),
    ('true', True, 'bool'), ('yes', True, 'bool'), ('On', True, 'bool'), ('n', False, 'bool'),
    ('FALSE', False, 'bool'), ('"1.0"', '1.0', 'string'), ("'true'", 'true', 'string'),
    ('heavy', 'heavy', 'string'), ('null', 'null', 'string'), ('~', '~', 'string'),
    ('1_000', '1_000', 'string'), ('[1, 2]', [1, 2], 'int[]'),
    ('[1.0, 2.5]', [1.0, 2.5], 'double[]'), ('[a, b]', ['a', 'b'], 'string[]'),
    ('[1, 2.0]', [1, 2.0], 'mixed[]'),
]


@pytest.mark.parametrize('text, value, kind', TYPED, ids=[t for t, _, _ in TYPED])
def test_a_value_is_typed_as_rcl_types_it(tmp_path, text, value, kind):
    f = tmp_path / 'p.yaml'
    f.write_text(f'/**:\n  ros__parameters:\n    x: {text}\n')
    (g,) = pf.file_values(str(f))
    assert (g.name, g.value, g.type, g.section) == ('x', value, kind, '/**')
    (c,) = pf.cli_values([f'x:={text}'])
    assert (c.value, c.type) == (value, kind)


def test_nested_names_sections_and_arguments(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('caster_sim:\n  ros__parameters:\n    qos_overrides:\n      /clock:\n'
                 '        depth: 5\n    m_C: 0.5\n/ns/other:\n  ros__parameters:\n    a: 1\n')
    got = [(g.section, g.name, g.value) for g in pf.file_values(str(f))]
    assert got == [('caster_sim', 'qos_overrides./clock.depth', 5),
                   ('caster_sim', 'm_C', 0.5), ('/ns/other', 'a', 1)]
    argv = ['prog', 'x', '--ros-args', '-r', '__node:=n', '-p', 'a:=1', '--params-file', 'f1',
            '--log-level', 'debug', '--', '-p', 'not:=ros', '--ros-args', '--param', 'b:=2',
            '--params-file', 'f2']
    assert pf.ros_arguments(argv) == (['f1', 'f2'], ['a:=1', 'b:=2'])


@pytest.mark.parametrize('section, node, applies', [
    ('/**', '/caster_sim', True), ('**', '/ns/caster_sim', True),
    ('/*', '/caster_sim', True), ('/*', '/ns/caster_sim', False),
    ('caster_sim', '/caster_sim', True), ('/caster_sim', '/caster_sim', True),
    ('caster_si', '/caster_sim', False), ('/ns/*', '/ns/caster_sim', True),
    ('/**/caster_sim', '/a/b/caster_sim', True), ('/treadmill', '/caster_sim', False),
])
def test_which_sections_are_for_a_node(section, node, applies):
    assert pf.applies(section, node) is applies


def _argv(tmp_path, *files, params=()):
    argv = ['sim_node', '--ros-args']
    for i, text in enumerate(files):
        f = tmp_path / f'f{i}.yaml'
        f.write_text(text)
        argv += ['--params-file', str(f)]
    for p in params:
        argv += ['-p', p]
    return argv


DEFAULTS = '/**:\n  ros__parameters:\n    m_C: 0.709\n    speed: 1.0\n    m_P: 0.2\n'
# (files after DEFAULTS, -p values, what the one line holds; None: accepted)
NODE_CASES = [
    (['/**:\n  ros__parameters:\n    m_C: "heavy"\n'], [],
     "[/**]: m_C='heavy' (a string): m_C takes a double in (0, 100] kg"),
    (['/**:\n  ros__parameters:\n    m_C: null\n'], [], "m_C='null' (a string)"),
    (['caster_sim:\n  ros__parameters:\n    m_C: [1, 2]\n'], [], 'm_C=[1, 2] (an int[])'),
    (['/**:\n  ros__parameters:\n    m_c: 1.0\n'], [],
     "m_c=1.0 is not a parameter of any node of the bench; did you mean 'm_C'?"),
    (['/caster_sim:\n  ros__parameters:\n    speed: 1.0\n'], [],
     'speed=1.0 is not a parameter of /caster_sim'),
    ([], ['m_C:=heavy'], "-p: m_C='heavy' (a string)"),
    ([], ['case:=2.0'], 'case=2.0 (a double): case takes an int in [1, 7]'),
    ([], ['publish_clock:=1'], 'publish_clock=1 (an int): publish_clock takes a bool'),
    ([], ['loop_mode:=5'], 'loop_mode=5 (an int): loop_mode takes a string'),
    ([], ['nosuch:=1'], 'nosuch=1 is not a parameter of /caster_sim'),
    (['/**:\n  ros__parameters:\n    m_C: 1\n'], [], None),        # an int for a double
    (['/treadmill:\n  ros__parameters:\n    nosuch: 1\n'], [], None),   # not this node's
    ([], ['use_sim_time:=true', 'qos_overrides./clock.depth:=5'], None),   # rclpy's own
    ([], ['m_C:=.nan'], None),          # the right type: the range is the node's to check
]


@pytest.mark.parametrize('files, params, said', NODE_CASES)
def test_a_node_refuses_what_rcl_would_drop(tmp_path, files, params, said):
    argv = _argv(tmp_path, DEFAULTS, *files, params=params)
    if said is None:
        pf.check_node('caster_sim', '/caster_sim', SIM, argv)
        return
    with pytest.raises(pf.ParamFileError) as e:
        pf.check_node('caster_sim', '/caster_sim', SIM, argv)
    assert said in str(e.value) and '\n' not in str(e.value), str(e.value)


def test_the_bench_check_covers_every_node_and_its_ranges(tmp_path):
    decls = pf.bench_declarations()
    assert set(decls) == {n for n, _, _ in pf.BENCH_NODES}
    ok = tmp_path / 'ok.yaml'
    ok.write_text(DEFAULTS + '    threshold: 2.0\n    topics: [/caster/imu]\n')
    pf.check_files([str(ok)], decls)
    for text, said in (
            ('/**:\n  ros__parameters:\n    duration: 5.0\n',
             '/pendulum refuses duration=5.0: duration=5 s is outside the allowed range (0, 1]'),
            ('/**:\n  ros__parameters:\n    peak_force: .nan\n', '/pendulum refuses'),
            ('treadmil:\n  ros__parameters:\n    speed: 1.0\n', 'section [treadmil] is for no'),
            ('/mcap_recorder:\n  ros__parameters:\n    topics: /caster/imu\n',
             "topics='/caster/imu' (a string): topics of /mcap_recorder takes a string[]")):
        bad = tmp_path / 'bad.yaml'
        bad.write_text(text)
        with pytest.raises(pf.ParamFileError) as e:
            pf.check_files([str(bad)], decls)
        assert said in str(e.value), str(e.value)


def test_an_undeclared_parameter_is_refused_by_its_name():
    """A name rclpy 7.1.6 gave as 'undeclared parameter(s): []' (its generator was used up)."""
    from caster_sim.ros.ros_params import Decl, ValidatedParameters, float_descriptor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['test'])
    try:
        node = rclpy.create_node('caster_sim', context=ctx)
        ValidatedParameters(node, [Decl('m_C', 0.709, float_descriptor('mass', 'kg'))],
                            argv=['test'])
        with pytest.raises(ParameterNotDeclaredException,
                           match=r"m_c \(not a parameter of /caster_sim; did you mean 'm_C'"):
            node.set_parameters([Parameter('m_c', value=1.0)])
        with pytest.raises(ParameterNotDeclaredException,
                           match=r'other \(not a parameter of /caster_sim\)'):
            node.set_parameters_atomically([Parameter('other', value=1.0)])
        # a value of another type: rclpy's reason named neither the parameter nor the value
        (r,) = node.set_parameters([Parameter('m_C', value='heavy')])
        assert not r.successful and r.reason.endswith(" for m_C='heavy'"), r.reason
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_a_file_rcl_would_refuse_or_that_would_never_end_is_one_line(tmp_path):
    import os
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    bomb = tmp_path / 'bomb.yaml'
    lines = ['/**:', '  ros__parameters:', '    a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]']
    lines += [f'    a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']' for i in range(1, 9)]
    bomb.write_text('\n'.join(lines) + '\n')
    deep = tmp_path / 'deep.yaml'
    deep.write_text('/**:\n  ros__parameters:\n    x: ' + '[' * 100_000 + ']' * 100_000 + '\n')
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(bytes(range(256)))
    for path, said in ((fifo, 'not a regular file'), (bomb, 'YAML aliases'),
                       (tmp_path / 'none.yaml', 'cannot be read as parameters'),
                       (deep, 'nested more than 64 levels'), (binary, 'not a text file')):
        with pytest.raises(pf.ParamFileError, match=said):
            pf.file_values(str(path))
