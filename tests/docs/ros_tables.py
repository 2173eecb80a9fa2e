"""The parameter tables of docs/ros-interfaces.md, built from the nodes' own declarations.

Each node is constructed in this process (not spun) and every parameter it declared is
read back with its descriptor, as ``ros2 param describe`` shows it: type, unit (the
``[unit]`` the descriptor's text ends with), default, range (the descriptor's
``additional_constraints``) and description. ``python -m tests.docs.ros_tables --write``
(from the checkout, with the workspace sourced) rewrites the tables between the
``<!-- parameters NODE -->`` and ``<!-- end parameters -->`` markers of the document.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'ros-interfaces.md'
# declared by rclpy itself, described in the document's text
BUILT_IN = {'use_sim_time', 'start_type_description_service'}
MARK = re.compile(r'(<!-- parameters (\S+) -->\n)(.*?)(<!-- end parameters -->)', re.S)
_TYPES = {1: 'bool', 2: 'int', 3: 'double', 4: 'string', 9: 'string[]'}


def _node_classes():
    from caster_bench.nodes.detector_node import DetectorNode
    from caster_bench.nodes.pendulum_node import PendulumNode
    from caster_bench.nodes.recorder_node import RecorderNode
    from caster_bench.nodes.swivel_damper_node import SwivelDamperNode
    from caster_bench.nodes.treadmill_node import TreadmillNode
    from caster_sim.nodes.sim_node import CasterSimNode
    from caster_sim.nodes.swivel_rig_node import SwivelRigNode
    return [CasterSimNode, SwivelRigNode, TreadmillNode, PendulumNode, DetectorNode,
            SwivelDamperNode, RecorderNode]


def _value_text(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return f'{v:g}'
    if isinstance(v, str):
        return f"'{v}'"
    if isinstance(v, (list, tuple)) or hasattr(v, 'tolist'):
        return '[' + ', '.join(_value_text(x) for x in list(v)) + ']'
    return str(v)


def _row(name: str, descriptor, value) -> str:
    text = descriptor.description
    unit = ''
    m = re.fullmatch(r'(.*) \[([^\]]+)\]', text, re.S)
    if m:
        text, unit = m.group(1), m.group(2)
    rng = descriptor.additional_constraints
    if unit and rng.endswith(' ' + unit):
        rng = rng[:-len(unit) - 1]
    cells = [f'`{name}`', _TYPES.get(descriptor.type, str(descriptor.type)), unit or '-',
             _value_text(value), rng, text + (' (read-only)' if descriptor.read_only else '')]
    return '| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |'


def _value(node, name: str):
    from rclpy.exceptions import ParameterUninitializedException
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:   # declared by type (the recorder's topics)
        return []


def node_tables() -> dict[str, str]:
    """Node name -> its parameter table (markdown), from a default-constructed node."""
    import rclpy
    tables = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)   # the recorder creates its bag in '.', its default output_dir
        try:
            for cls in _node_classes():
                node = cls(context=ctx)
                try:
                    names = sorted(set(node._parameters) - BUILT_IN,
                                   key=list(node._parameters).index)
                    rows = [_row(n, node.describe_parameter(n), _value(node, n))
                            for n in names]
                    tables[node.get_name()] = '\n'.join(
                        ['| Parameter | Type | Unit | Default | Range | Meaning |',
                         '|---|---|---|---|---|---|'] + rows) + '\n'
                finally:
                    if hasattr(node, 'finish'):
                        node.finish()
                    node.destroy_node()
        finally:
            os.chdir(cwd)
            rclpy.try_shutdown(context=ctx)
    return tables


def doc_tables(text: str) -> dict[str, str]:
    """Node name -> the table between its markers in the document's ``text``."""
    return {m.group(2): m.group(3) for m in MARK.finditer(text)}


def write(path: Path = DOC) -> None:
    """Rewrite the marked tables of ``path`` (a new file renamed over it)."""
    tables = node_tables()
    text = MARK.sub(lambda m: m.group(1) + tables.get(m.group(2), m.group(3)) + m.group(4),
                    path.read_text())
    tmp = path.with_suffix('.md.new')
    tmp.write_text(text)
    tmp.replace(path)


def main(argv=None) -> int:
    """Print the tables, or with ``--write`` put them into the document."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--write', action='store_true', help=f'rewrite the tables of {DOC}')
    args = p.parse_args(argv)
    if args.write:
        write()
        return 0
    for name, table in node_tables().items():
        print(f'<!-- parameters {name} -->\n{table}<!-- end parameters -->\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
