"""`replace_whole`: a generated file is replaced whole or not at all, nothing else touched."""

from __future__ import annotations

import pytest

from caster_bench.outputs import replace_whole


def test_replaces_the_file_and_touches_no_other(tmp_path):
    out = tmp_path / 'report.md'
    out.write_text('old report')
    neighbour = tmp_path / 'report.md.tmp'      # a user's file with the obvious temp name
    neighbour.write_text('keep me')
    replace_whole(out, 'new report')
    assert out.read_text() == 'new report'
    assert neighbour.read_text() == 'keep me'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['report.md', 'report.md.tmp']


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / 'report.md'
    out.write_text('old report')
    with pytest.raises(UnicodeEncodeError):
        replace_whole(out, 'half \udcff written')    # not encodable: the write fails midway
    assert out.read_text() == 'old report'
    assert [p.name for p in tmp_path.iterdir()] == ['report.md']
