"""Bad records and files for identify and calibrate: one line naming what is wrong, exit 2.

No traceback, nothing overwritten. The commands run in-process (the same main() as the
installed `caster-bench`); the recording without a swing is made on DDS.
"""

from __future__ import annotations

import math

import pytest

from tests.identify._cli import bad_input, in_process as caster_bench, record_swing


@pytest.fixture(scope='module')
def no_swing_bag(tmp_path_factory):
    """Return a real rig recording whose pendulum was released inside the friction band."""
    return record_swing(tmp_path_factory.mktemp('still'), 'release_angle=0.001')


def _csv(path, rows, header='time_s,accel_y_mps2'):
    path.write_text(header + '\n' + ''.join(f'{a},{b}\n' for a, b in rows))
    return str(path)


def _shimmy_rows(n=6000):
    return [((k + 1) * 1e-3, 30.0 * math.sin(2 * math.pi * 22.0 * (k + 1) * 1e-3))
            for k in range(n)]


def _calibrate(path):
    return caster_bench('calibrate', path, '--case', '1', '--speed', '2', '--fit', 'K_Ay,mu_S')


def test_bad_csv_files(tmp_path):
    rows = _shimmy_rows()
    bad_input(_calibrate(_csv(tmp_path / 'a.csv', rows, 'time_s,accel_x')),
              'missing column', 'accel_y_mps2')
    nan = list(rows)
    nan[100] = (nan[100][0], 'nan')
    bad_input(_calibrate(_csv(tmp_path / 'b.csv', nan)), 'line 102', 'not finite')
    back = list(rows)
    back[50] = (back[48][0], back[50][1])
    bad_input(_calibrate(_csv(tmp_path / 'c.csv', back)), 'line 52', 'does not increase')
    bad_input(_calibrate(_csv(tmp_path / 'd.csv', rows[:40])), '40 samples', 'too short')
    decayed = [(t, 0.0) for t, _ in rows]
    bad_input(_calibrate(_csv(tmp_path / 'e.csv', decayed)), 'no sustained shimmy')
    bad_input(_calibrate(str(tmp_path / 'missing.csv')), 'missing.csv')


def test_bad_bags(no_swing_bag, tmp_path):
    bad_input(caster_bench('identify', no_swing_bag), 'no swing in the record')
    bad_input(caster_bench('identify', no_swing_bag, '--topic', '/caster/imu'),
              'no messages on /caster/imu', '/swivel_rig/imu')
    bad_input(caster_bench('calibrate', no_swing_bag, '--case', '1', '--speed', '2',
                           '--fit', 'K_Ay'), 'no messages on /caster/imu')
    bad_input(caster_bench('identify', str(tmp_path / 'nothing')), 'not a readable bag')


def test_existing_files_are_never_overwritten(no_swing_bag, tmp_path):
    keep = tmp_path / 'mine.yaml'
    keep.write_text('precious\n')
    bad_input(caster_bench('identify', no_swing_bag, '--write-params', str(keep)),
              'exists already')
    bad_input(caster_bench('calibrate', 'x.csv', '--case', '1', '--speed', '2', '--fit',
                           'K_Ay', '--write-params', str(keep)), 'exists already')
    bad_input(caster_bench('simulate', '--case', '1', '--speed', '2', '--csv', str(keep)),
              'exists already')
    assert keep.read_text() == 'precious\n'


def test_bad_arguments(tmp_path):
    rows = _csv(tmp_path / 'ok.csv', _shimmy_rows())
    bad_input(caster_bench('calibrate', rows, '--case', '1', '--speed', '2', '--fit',
                           'K_Ay,nonsense'), 'nonsense')
    bad_input(caster_bench('calibrate', rows, '--case', '1', '--speed', '99', '--fit',
                           'K_Ay'), 'speed=99')
    bad_input(caster_bench('rig', '--set', 'r_s=-1'), 'r_s=-1')
    bad_input(caster_bench('rig', '--set', 'bogus=1'), 'bogus')
    bad_input(caster_bench('identify', 'x', '--set', 'c_A=1'), 'c_A')
