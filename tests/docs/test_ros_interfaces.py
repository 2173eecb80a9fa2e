"""docs/ros-interfaces.md cannot drift from the nodes and from caster_sim.ros.contract.

The parameter tables must be exactly what the nodes declare (built by
tests/docs/ros_tables.py from default-constructed nodes: names, types, units, defaults,
ranges, descriptions); every node, topic and service name of the contract has its place in
the document, and every machine message's layout is written there field by field.
"""

from __future__ import annotations

import re

import pytest

from caster_sim.ros import contract
from tests.docs.ros_tables import DOC, doc_tables, node_tables

TEXT = DOC.read_text()


@pytest.fixture(scope='module')
def tables(ros_domain_id):
    return node_tables()


def test_every_node_has_its_generated_table(tables):
    documented = doc_tables(TEXT)
    assert set(documented) == set(tables), 'nodes with a parameter table'
    for name, table in tables.items():
        assert documented[name] == table, (
            f'/{name}: the table in {DOC.name} differs from the declarations; '
            'regenerate: python -m tests.docs.ros_tables --write')


def test_every_node_of_the_contract_has_a_section():
    nodes = {v for k, v in vars(contract).items() if k.endswith('_NODE')}
    assert nodes, 'no node names in the contract'
    for name in nodes:
        assert re.search(rf'^## /{name} \(`ros2 run ', TEXT, re.M), f'no section for /{name}'


def test_every_topic_and_service_of_the_contract_is_documented():
    names = {k: v for k, v in vars(contract).items()
             if k.endswith(('_TOPIC', '_SERVICE')) and isinstance(v, str)}
    assert len(names) >= 10
    missing = [f'{k}={v}' for k, v in names.items() if f'`{v}`' not in TEXT]
    assert not missing, f'not in {DOC.name}: {missing}'


def test_every_machine_message_layout_is_written_field_by_field():
    layouts = {k: v for k, v in vars(contract).items() if k.endswith('_FIELDS')}
    assert len(layouts) >= 4
    for k, fields in layouts.items():
        assert f"`[{', '.join(fields)}]`" in TEXT, f'{k} layout not in {DOC.name}'
