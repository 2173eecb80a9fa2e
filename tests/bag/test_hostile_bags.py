"""Damaged and foreign bags: a clean line for every one, never a traceback or a hang.

Each bag is built with the project's writer (the files are intact MCAP) and holds what a
foreign recorder or a damaged disk could leave: messages that are not their channel's type
(too short, JSON, another encapsulation), a topic of another type under the Imu's name, log
times beyond 2^63, a garbage acknowledgement; or a hostile directory (a FIFO in place of
metadata.yaml, an alias bomb in custom_data, megabytes of bytes that look like records).
info reports the messages that do not decode as damage (exit 3) and analyze does too (the
analysis covers the rest); a topic that is not Imu given to analyze is one line, exit 2.
recover keeps such messages as they are and says so; info on its output is clean of
tracebacks. Every command runs through the fork runner with a timeout: no hang.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import time
from pathlib import Path

import pytest

from tests.bag._helpers import QOS, _ser, imu, write_bag

T0 = 1_700_000_000_000_000_000


def digest(folder) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).iterdir()) if p.is_file()}


def bag_with(path, imu_payload=None, n=2000, imu_type='sensor_msgs/msg/Imu', log=None,
             extra=()):
    """Write a bag of ``n`` Imu (``imu_payload(i, good)`` may replace the bytes) and a hit.

    ``extra``: (topic, type, payload) messages written once each, at the middle.
    """
    from std_msgs.msg import Float64MultiArray

    from caster_bench.bag.writer import BagWriter
    w = BagWriter(str(path))
    ti = w.add_topic('/caster/imu', imu_type, [QOS])
    th = w.add_topic('/pendulum/hit', 'std_msgs/msg/Float64MultiArray', [QOS])
    tx = {}
    for topic, type_name, _ in extra:
        if topic not in tx:
            tx[topic] = w.add_topic(topic, type_name, [QOS])
    for i in range(n):
        t = T0 + i * 1_000_000 if log is None else log(i)
        good = _ser(imu(i))
        w.write(ti, t, good if imu_payload is None else imu_payload(i, good), t, i + 1)
        if i == 100:
            w.write(th, t, _ser(Float64MultiArray(data=[0.1, 0.01, 20.0])), t, 0)
        if i == n // 2:
            for topic, _, payload in extra:
                w.write(tx[topic], t, payload, t, 0)
    w.close()
    return path


def _short(i, good):
    return good[:20] if i % 7 == 0 else good


def _json(i, good):
    return b'{"linear_acceleration": {"y": 1.0}}' if i % 5 == 0 else good


def _order(i, good):
    return b'\x00\x02' + good[2:] if i % 3 == 0 else good      # encapsulation 0x0002


@pytest.mark.parametrize('make, code, text', [
    (lambda p: bag_with(p, _short), 3, '/caster/imu: 286 message(s) do not decode as '
                                       'sensor_msgs/msg/Imu'),
    (lambda p: bag_with(p, _json), 3, 'do not decode as sensor_msgs/msg/Imu'),
    (lambda p: bag_with(p, _order), 3, 'encapsulation 0x0002 is not plain CDR'),
    (lambda p: bag_with(p, extra=[('/clock', 'rosgraph_msgs/msg/Clock', b'\x00\x01\x00')]), 3,
     '/clock: 1 message(s) do not decode'),
    (lambda p: bag_with(p, log=lambda i: (1 << 63) + i * 1_000_000), 0, 'Apr 11 2262'),
    (lambda p: bag_with(p, imu_type='std_msgs/msg/String',
                        imu_payload=lambda i, g: _ser(_string('x'))), 0, 'std_msgs/msg/String'),
])
def test_info_reports_what_does_not_decode(cli_runner, tmp_path, make, code, text):
    bag = make(tmp_path / 'bag')
    r = cli_runner.run(['info', str(bag)], tmp_path, timeout=60)
    assert r.returncode == code, r.stdout + r.stderr
    assert 'Traceback' not in r.stdout + r.stderr and not r.timed_out
    assert text in r.stdout, r.stdout
    if code == 3:
        assert 'caster-bench recover' not in r.stdout    # recover cannot make them decode


def _string(text):
    from std_msgs.msg import String
    return String(data=text)


@pytest.mark.parametrize('make, code, text', [
    (lambda p: bag_with(p, _short), 3, 'DAMAGED: /caster/imu: 286 message(s)'),
    (lambda p: bag_with(p, _json), 3, 'DAMAGED: /caster/imu'),
    (lambda p: bag_with(p, _order), 3, 'DAMAGED: /caster/imu'),
    (lambda p: bag_with(p, log=lambda i: (1 << 63) + i * 1_000_000), 0, ''),
    (lambda p: bag_with(p, extra=[('/caster_sim/hit_ack', 'std_msgs/msg/Float64MultiArray',
                                   b'\x00\x01\x00\x00\xff\xff\xff\xff')]), 3,
     'DAMAGED: /caster_sim/hit_ack: 1 message(s) do not decode'),
    (lambda p: bag_with(p, extra=[('/caster/state', 'std_msgs/msg/String',
                                   _ser(_string('fast')))]), 3,
     'the topic is std_msgs/msg/String, not sensor_msgs/msg/JointState'),
    (lambda p: bag_with(p, imu_payload=lambda i, g: g[:30]), 2, 'no /caster/imu samples'),
    (lambda p: bag_with(p, imu_type='std_msgs/msg/String',
                        imu_payload=lambda i, g: _ser(_string('x'))), 2,
     '/caster/imu is std_msgs/msg/String, not sensor_msgs/msg/Imu'),
])
def test_analyze_says_what_does_not_decode(cli_runner, tmp_path, make, code, text):
    bag = make(tmp_path / 'bag')
    r = cli_runner.run(['analyze', str(bag)], tmp_path, timeout=60)
    assert 'Traceback' not in r.stdout + r.stderr and not r.timed_out, r.stderr
    assert r.returncode in ((code,) if code != 0 else (0, 1)), r.stdout + r.stderr
    assert text in r.stderr, r.stderr
    if code == 2:
        assert len(r.lines) == 1, r.stderr


def test_analyze_of_the_clock_topic_is_one_line(cli_runner, tmp_path):
    bag = bag_with(tmp_path / 'bag', extra=[('/clock', 'rosgraph_msgs/msg/Clock',
                                             b'\x00\x01\x00\x00' + struct.pack('<iI', 1, 0))])
    r = cli_runner.run(['analyze', str(bag), '--imu-topic', '/clock'], tmp_path)
    assert r.returncode == 2 and len(r.lines) == 1, r.stderr
    assert '/clock is rosgraph_msgs/msg/Clock, not sensor_msgs/msg/Imu' in r.lines[0]


def test_a_bit_flipped_in_the_first_chunk(cli_runner, tmp_path):
    bag = write_bag(tmp_path / 'bag', n_imu=6000) and tmp_path / 'bag'
    f = bag / 'bag_0.mcap'
    data = bytearray(f.read_bytes())
    at = data.find(b'sensor_msgs/msg/Imu') - 40      # inside the first chunk, before its data
    data[at] ^= 0x01
    f.write_bytes(data)
    for cmd in ('info', 'analyze'):
        r = cli_runner.run([cmd, str(bag)], tmp_path, timeout=60)
        assert 'Traceback' not in r.stdout + r.stderr, r.stderr
        assert r.returncode in (2, 3), (cmd, r.returncode, r.stdout + r.stderr)


def test_recover_keeps_what_does_not_decode_and_says_so(cli_runner, tmp_path):
    bag = bag_with(tmp_path / 'bag', _short)
    before = digest(bag)
    r = cli_runner.run(['recover', str(bag)], tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert '(no damage in the file)' in r.stdout
    assert 'kept as they are: /caster/imu: 286 message(s) do not decode' in r.stdout
    assert digest(bag) == before
    info = cli_runner.run(['info', f'{bag}.recovered'], tmp_path, timeout=60)
    assert info.returncode == 3 and 'Traceback' not in info.stdout + info.stderr
    assert 'do not decode as sensor_msgs/msg/Imu' in info.stdout


def test_a_fifo_in_place_of_metadata_yaml_does_not_hang(cli_runner, tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=2000)
    (bag / 'metadata.yaml').unlink()
    os.mkfifo(bag / 'metadata.yaml')
    for cmd, code in (('info', 3), ('analyze', 3)):
        r = cli_runner.run([cmd, str(bag)], tmp_path, timeout=30)
        assert not r.timed_out, f'{cmd} hangs on a FIFO'
        assert r.returncode in (code, 1) if cmd == 'analyze' else r.returncode == code
        assert 'is a FIFO' in r.stdout + r.stderr, r.stdout + r.stderr
    r = cli_runner.run(['recover', str(bag)], tmp_path, timeout=30)
    assert r.returncode == 0 and 'is a FIFO' in r.stdout, r.stdout + r.stderr
    assert (bag / 'metadata.yaml').is_fifo()


def test_an_alias_bomb_in_custom_data_is_refused_at_once(cli_runner, tmp_path):
    from tests.cli._hostile import alias_bomb
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=2000)
    meta = (bag / 'metadata.yaml').read_text()
    bomb = alias_bomb(9).replace('\n', '\n    ')
    meta = meta.replace('  custom_data:\n', '  custom_data:\n    ' + bomb + '\n', 1)
    (bag / 'metadata.yaml').write_text(meta)
    for args in (['info', str(bag), '--json'], ['recover', str(bag)]):
        r = cli_runner.run(args, tmp_path, timeout=30)
        assert not r.timed_out and r.seconds < 20, f'{args[0]} took {r.seconds:.0f} s'
        assert 'Traceback' not in r.stdout + r.stderr
        assert 'alias bomb' in r.stdout + r.stderr, r.stdout + r.stderr
        assert r.returncode == (3 if args[0] == 'info' else 0), r.stdout + r.stderr
    assert len((tmp_path / 'bag.recovered' / 'metadata.yaml').read_text()) < 20_000


@pytest.mark.parametrize('filler', [b'\x04', b'\x06', b'\x03\x00\x00'])
def test_megabytes_that_look_like_records_are_searched_in_linear_time(
        cli_runner, tmp_path, filler):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'x.mcap').write_bytes(b'\x89MCAP0\r\n' + filler * ((4 << 20) // len(filler)))
    r = cli_runner.run(['info', str(bag)], tmp_path, timeout=60)
    assert not r.timed_out, 'the damage search is not linear'
    assert r.returncode == 2 and len(r.lines) == 1 and 'nothing readable' in r.lines[0]


def test_a_file_that_shrinks_while_it_is_read_is_a_damage_line(tmp_path):
    from caster_bench.bag.scan import Scanner
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=60_000)
    f = bag / 'bag_0.mcap'
    size = f.stat().st_size
    assert size > 2 << 20                    # more than the reader's window
    s = Scanner(str(f))
    n = 0
    for _ in s.records():
        n += 1
        if n == 100:
            os.truncate(f, size // 2)        # a mapping would SIGBUS on the next page
    assert any('got shorter while it was read' in str(d) for d in s.health.damage)
    assert 0 < s.health.messages < 60_000


@pytest.mark.parametrize('layout', ['output below a link to the bag', 'the bag is a link'])
def test_recover_never_writes_into_its_input_through_a_link(cli_runner, tmp_path, layout):
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=2000)
    link = tmp_path / 'link'
    os.symlink(bag, link)
    args = ['recover', str(bag), '-o', str(link / 'inside')] if layout.startswith('output') \
        else ['recover', str(link), '-o', str(bag / 'inside')]
    before = digest(bag)
    r = cli_runner.run(args, tmp_path)
    assert r.returncode == 2 and len(r.lines) == 1, r.stdout + r.stderr
    assert 'lies inside the bag' in r.lines[0]
    assert digest(bag) == before and not (bag / 'inside').exists()
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']


def test_recover_output_that_appears_meanwhile_is_not_replaced(tmp_path):
    """The new bag is renamed into place only if the name is still free."""
    from caster_bench.bag.recover import recover
    from caster_sim.physics.params import ParameterError
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=2000)
    out = tmp_path / 'out'
    import caster_bench.bag.recover as rec_mod
    real = rec_mod._write_metadata

    def late(*args):
        real(*args)
        out.mkdir()                                 # someone else's folder, just in time
        (out / 'theirs').write_text('keep')
    rec_mod._write_metadata = late
    try:
        with pytest.raises(ParameterError, match='appeared while the command ran'):
            recover(str(bag), str(out))
    finally:
        rec_mod._write_metadata = real
    assert [p.name for p in out.iterdir()] == ['theirs']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'out']


def test_info_of_huge_log_times_in_json(cli_runner, tmp_path):
    bag = bag_with(tmp_path / 'bag', log=lambda i: (1 << 64) - 10_000_000_000 + i * 1_000_000)
    t0 = time.monotonic()
    r = cli_runner.run(['info', str(bag), '--json'], tmp_path)
    assert r.returncode == 0 and '"start_ns": 18446744063709551616' in r.stdout, r.stdout
    assert time.monotonic() - t0 < 60
    shutil.rmtree(bag)


def test_a_record_longer_than_any_recorder_writes_is_never_read_into_memory(tmp_path,
                                                                            monkeypatch):
    """A damaged length that still fits the file (here: every chunk, with the bound at 1 kB)."""
    import caster_bench.bag.scan as scan
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=2000)
    opened = []
    real = scan._chunk_records

    def spy(rec, a, b):
        opened.append(b - a)
        return real(rec, a, b)
    monkeypatch.setattr(scan, 'MAX_RECORD', 1000)
    monkeypatch.setattr(scan, '_chunk_records', spy)
    s = scan.Scanner(str(bag / 'bag_0.mcap'))
    list(s.records())
    assert any('more than any recorder writes (1000 bytes)' in str(d) for d in s.health.damage)
    assert opened and max(opened) <= 1000 + 9, 'a chunk longer than the bound was read'
