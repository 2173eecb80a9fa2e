"""Damaged bags: recover saves everything a reader can read, info/analyze say what is wrong.

The expected counts come from mcap's own readers on the undamaged original (never from
the code under test): every message of the original, less those of a chunk the test
damaged, or what a streaming reader gets out of a cut file. The recovered bag is counted
with rosbags. The damaged input must be byte-identical after recover.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from tests.bag._helpers import run_cli, write_bag

TS = get_typestore(Stores.ROS2_JAZZY)


def topic_counts(path) -> dict[str, int]:
    """Per topic, the messages mcap's CRC-checking reader reads from an intact file."""
    out: dict[str, int] = {}
    with open(path, 'rb') as f:
        for _s, ch, _m in make_reader(f, validate_crcs=True).iter_messages(
                log_time_order=False):
            out[ch.topic] = out.get(ch.topic, 0) + 1
    return out


def chunk_counts(path) -> list[tuple[int, int, dict[str, int]]]:
    """(offset, length, per-topic messages) of every chunk, with mcap's stream reader."""
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    spans = [(ci.chunk_start_offset, ci.chunk_length) for ci in summary.chunk_indexes]
    out = []
    with open(path, 'rb') as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    for (off, n), ch in zip(spans, chunks):
        c: dict[str, int] = {}
        for r in breakup_chunk(ch):
            if isinstance(r, Message):
                c[topics[r.channel_id]] = c.get(topics[r.channel_id], 0) + 1
        out.append((off, n, c))
    return out


def streamed_counts(path) -> dict[str, int]:
    """Return what a streaming reader reads out of a damaged file before it gives up."""
    out: dict[str, int] = {}
    with open(path, 'rb') as f:
        try:
            for _s, ch, _m in NonSeekingReader(f, validate_crcs=True).iter_messages(
                    log_time_order=False):
                out[ch.topic] = out.get(ch.topic, 0) + 1
        except Exception:  # noqa: BLE001 - the damage (EndOfFile, struct.error, CRC)
            pass
    return out


def rosbags_counts(bag) -> dict[str, int]:
    out: dict[str, int] = {}
    with AnyReader([Path(bag)], default_typestore=TS) as r:
        for c, _t, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            out[c.topic] = out.get(c.topic, 0) + 1
    return out


def digest(folder) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).iterdir()) if p.is_file()}


def minus(a: dict, b: dict) -> dict:
    return {k: a[k] - b.get(k, 0) for k in a if a[k] - b.get(k, 0)}


@pytest.fixture(scope='module')
def original(tmp_path_factory):
    bag = tmp_path_factory.mktemp('orig') / 'bag'
    written = write_bag(bag, n_imu=6000)
    f = bag / 'bag_0.mcap'
    assert topic_counts(f) == written
    chunks = chunk_counts(f)
    assert len(chunks) >= 4
    return bag, written, chunks


def damaged(kind, original, tmp_path):
    """Make a damaged copy of the original; return it and the per-topic counts readable from it."""
    src, written, chunks = original
    bag = tmp_path / 'work' / 'bag'
    shutil.copytree(src, bag)
    f = bag / 'bag_0.mcap'
    data = bytearray(f.read_bytes())
    if kind == 'magic':
        data[:8] = b'GARBAGE!'
        f.write_bytes(data)
        return bag, written                 # all readable once the 8 bytes are restored
    if kind == 'flipped':
        off, n, lost = chunks[2]
        for k in (n // 3, n // 2, 2 * n // 3):
            data[off + k] ^= 0xFF
        f.write_bytes(data)
        return bag, minus(written, lost)
    if kind == 'truncated':
        f.write_bytes(data[:int(len(data) * 0.6)])
        expect = streamed_counts(f)
        assert 0 < sum(expect.values()) < sum(written.values())
        return bag, expect
    if kind == 'renamed':
        new = bag.parent / 'renamed'
        os.rename(bag, new)
        return new, written
    if kind == 'copied':
        new = bag.parent / 'copy_of_bag'
        shutil.copytree(bag, new)
        shutil.rmtree(bag)
        return new, written
    if kind == 'renamed_file':
        os.rename(f, bag / 'something else.mcap')
        return bag, written
    if kind == 'no_metadata':
        (bag / 'metadata.yaml').unlink()
        return bag, written
    if kind == 'garbage_metadata':
        (bag / 'metadata.yaml').write_bytes(bytes(range(256)) * 4)
        return bag, written
    raise AssertionError(kind)


KINDS = ['magic', 'flipped', 'truncated', 'renamed', 'copied', 'renamed_file', 'no_metadata',
         'garbage_metadata']


@pytest.mark.parametrize('kind', KINDS)
def test_recover_keeps_every_readable_message(kind, original, tmp_path):
    bag, expect = damaged(kind, original, tmp_path)
    before = digest(bag)
    r = run_cli('recover', str(bag))
    assert r.returncode == 0, r.stdout + r.stderr
    out = Path(str(bag) + '.recovered')
    assert f'bag {out}:' in r.stdout and 'is unchanged' in r.stdout
    assert digest(bag) == before, 'the input was changed'
    assert rosbags_counts(out) == expect, r.stdout
    for topic, n in expect.items():
        assert f'{topic}: {n} messages saved' in r.stdout
    if kind in ('no_metadata', 'garbage_metadata'):
        assert 'rebuilt from the data (the original:' in r.stdout
    if kind == 'flipped':
        assert '1 of ' in r.stdout and 'chunks skipped as damaged' in r.stdout
    # the recovered bag is clean, and never overwritten
    assert run_cli('info', str(out)).returncode == 0
    again = run_cli('recover', str(bag))
    assert again.returncode == 2 and 'never overwritten' in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1 and not again.stdout
    assert digest(bag) == before


@pytest.mark.parametrize('kind,code,text', [
    ('magic', 3, 'bad magic'), ('flipped', 3, 'damaged chunk skipped'),
    ('truncated', 3, 'run past the end'), ('renamed', 0, ''), ('copied', 0, ''),
    ('renamed_file', 3, 'not listed in metadata.yaml'), ('no_metadata', 3, 'no metadata.yaml'),
    ('garbage_metadata', 3, 'not valid YAML')])
def test_info_and_analyze_report_damage(kind, code, text, original, tmp_path):
    bag, expect = damaged(kind, original, tmp_path)
    r = run_cli('info', str(bag))
    assert r.returncode == code, r.stdout + r.stderr
    assert 'Traceback' not in r.stdout + r.stderr
    assert text in r.stdout
    assert f'Messages:          {sum(expect.values())}' in r.stdout
    assert ('caster-bench recover' in r.stdout) == (code != 0)
    a = run_cli('analyze', str(bag))
    assert 'Traceback' not in a.stdout + a.stderr
    # undamaged: the synthetic verdicts disagree with the samples (exit 1, not damage)
    assert a.returncode == (code or 1), a.stdout + a.stderr
    assert ('DAMAGED' in a.stderr) == bool(code) and text in a.stderr


def _empty_mcap(tmp_path):
    bag = tmp_path / 'empty'
    bag.mkdir()
    (bag / 'empty_0.mcap').write_bytes(b'')
    return bag


def _garbage_only(tmp_path):
    bag = tmp_path / 'garbage'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes(b'\xff\xfe\x00rosbag2: [')
    return bag


def _plain_file(tmp_path):
    p = tmp_path / 'notes.txt'
    p.write_text('not a bag\n')
    return p


def _garbage_mcap(tmp_path):
    bag = tmp_path / 'noise'
    bag.mkdir()
    (bag / 'noise_0.mcap').write_bytes(os.urandom(5000))
    return bag


@pytest.mark.parametrize('make', [_empty_mcap, _garbage_only, _plain_file, _garbage_mcap,
                                  lambda p: p / 'missing'],
                         ids=['empty_mcap', 'garbage_metadata_only', 'plain_file',
                              'random_bytes_mcap', 'missing_path'])
@pytest.mark.parametrize('command', ['info', 'analyze', 'recover'])
def test_unusable_input_is_one_line_exit_2(command, make, tmp_path):
    path = make(tmp_path)
    before = digest(path) if Path(path).is_dir() else None
    r = run_cli(command, str(path))
    assert r.returncode == 2, r.stdout + r.stderr
    text = (r.stdout + r.stderr).strip()
    assert len(text.splitlines()) == 1 and 'error' in text and 'Traceback' not in text, text
    assert not Path(str(path) + '.recovered').exists()
    if before is not None:
        assert digest(path) == before


def test_recover_refuses_an_output_inside_the_bag(original, tmp_path):
    bag, _ = damaged('magic', original, tmp_path)
    r = run_cli('recover', str(bag), '-o', str(bag / 'inside'))
    assert r.returncode == 2 and 'inside the bag' in r.stderr
