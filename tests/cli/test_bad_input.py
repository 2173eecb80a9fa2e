"""Every kind of bad input to `caster-bench` and to the nodes: one line, exit 2, nothing lost.

Each row runs the installed `caster-bench` as a user does (a subprocess in a scratch folder,
with the test run's DDS isolation) and checks: exit code 2, exactly one line on stderr and
it names the offending value, no traceback, and no file of the folder created, changed or
removed (hashes before and after). The node rows start each executable as `ros2 run` does
with a bad `--ros-args -p` value: exit code 2, one line naming the value and the limit, and
nothing written either.

"Unwritable" as root: a folder made immutable with `chattr +i` (root may write into any
folder whatever its mode, but not into an immutable one); as another user `chmod 555`.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import pytest

from tests.integration._executables import executable

# scheduled first (conftest.py): a command line per row: 150 processes
pytestmark = pytest.mark.heavy

# (kind, arguments, text the error line must hold: the offending value)
ROWS = [
    # --- Table II cases
    ('case', ['stability', '--case', '9'], 'case=9'),
    ('case', ['stability', '--case', '0'], 'case=0'),
    ('case', ['stability', '--case', 'x'], "case='x'"),
    ('case', ['stability', '--case', '1.5'], "case='1.5'"),
    ('case', ['occurrence', '--case', '9'], 'case=9'),
    ('case', ['occurrence', '--case', 'none'], "case='none'"),
    ('case', ['simulate', '--case', '8', '--speed', '1'], 'case=8'),
    ('case', ['run', '--case', '-1'], 'case=-1'),
    ('case', ['perf', '--cases', '1,9'], 'case=9'),
    ('case', ['damper', '--case', '9', '--gains', '0.01', '--offline'], 'case=9'),
    ('number', ['damper', '--gains', '-1', '--offline'], 'gain=-1'),
    ('number', ['damper', '--gains', '0.01', '--delay', '0.5', '--offline'], 'delay_s=0.5'),
    ('conflict', ['chart', '--damper-delay', '0.01', '--eccentric-lengths', '0.02', '--speeds',
                  '0.5', '--out', 'chart'], '--damper-delay given without a damper'),
    # --- numbers: NaN, inf, negative, zero, out of range, not a number, not whole
    ('number', ['simulate', '--case', '1', '--speed', 'nan'], 'speed=nan'),
    ('number', ['simulate', '--case', '1', '--speed', '-inf'], 'speed=-inf'),
    ('number', ['simulate', '--case', '1', '--speed', '-1e3'], 'speed=-1000'),
    ('number', ['simulate', '--case', '1', '--speed', '0'], 'speed=0'),
    ('number', ['simulate', '--case', '1', '--speed', '16'], 'speed=16'),
    ('number', ['simulate', '--case', '1', '--speed', 'fast'], "speed='fast'"),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--duration', '0'], 'duration=0'),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--duration', 'inf'],
     'duration=inf'),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--peak', '1e5'], 'peak=100000'),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--pulse-duration', '0'],
     'pulse_duration=0'),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--hit-time', '-0.5'],
     'hit_time=-0.5'),
    ('number', ['simulate', '--case', '1', '--speed', '1', '--threshold', 'nan'],
     'threshold=nan'),
    ('number', ['occurrence', '--resolution', '0'], 'resolution=0'),
    ('number', ['occurrence', '--real-time-factor', '0'], 'real_time_factor=0'),
    ('number', ['occurrence', '--real-time-factor', 'inf'], 'real_time_factor=inf'),
    ('number', ['run', '--speed', '-1'], 'speed=-1'),
    ('number', ['run', '--speed', '15.5'], 'speed=15.5'),
    ('number', ['run', '--real-time-factor', '101'], 'real_time_factor=101'),
    ('number', ['run', '--real-time-factor', 'x'], "real_time_factor='x'"),
    ('number', ['run', '--duration', 'nan'], 'duration=nan'),
    ('number', ['run', '--fire-at', '1', '-2'], 'fire_at=-2'),
    ('number', ['run', '--ready-timeout', '0'], 'ready_timeout=0'),
    ('number', ['chart', '--resolution', 'nan'], 'resolution=nan'),
    ('number', ['chart', '--duration', '-1'], 'duration=-1'),
    ('number', ['chart', '--threshold', '0'], 'threshold=0'),
    ('number', ['chart', '--workers', '0'], 'workers=0'),
    ('number', ['chart', '--workers', '2.5'], "workers='2.5'"),
    ('number', ['perf', '--speed-factor', 'nan'], 'speed_factor=nan'),
    ('number', ['perf', '--repeats', '0'], 'repeats=0'),
    ('number', ['fire', '--timeout', '0'], 'timeout=0'),
    ('number', ['fire', '--verdict-timeout', '-inf'], 'verdict_timeout=-inf'),
    # --- lists and ranges (V1,V2,... and START:STOP:N)
    ('list', ['occurrence', '--speeds', '0.5,x'], "speed='x'"),
    ('list', ['occurrence', '--speeds', '2,1'], '1 m/s follows 2 m/s'),
    ('list', ['occurrence', '--speeds', '0.5,20'], 'speed=20'),
    ('list', ['occurrence', '--speeds', ''], 'the speed list is empty'),
    ('list', ['chart', '--speeds', '2:1:5'], "'2:1:5'"),
    ('list', ['chart', '--speeds', '0:1:5'], "'0:1:5'"),
    ('list', ['chart', '--speeds', '1:2:x'], "'1:2:x'"),
    ('list', ['chart', '--speeds', '1:2'], "'1:2'"),
    ('list', ['chart', '--speeds', '0.5,,1'], "'0.5,,1'"),
    ('list', ['chart', '--eccentric-lengths', '0.01,0.02'], 'eccentric length 0.01'),
    ('list', ['chart', '--eccentric-lengths', '0.03,0.02'], '0.02 follows 0.03'),
    # --- NAME=VALUE overrides
    ('set', ['stability', '--set', 'foo=1'], "'foo'"),
    ('set', ['stability', '--set', 'm_C=nan'], 'm_C=nan'),
    ('set', ['stability', '--set', 'm_C=-1'], 'm_C=-1'),
    ('set', ['stability', '--set', 'm_C=heavy'], "m_C='heavy'"),
    ('set', ['stability', '--set', 'm_C'], "'m_C'"),
    ('set', ['stability', '--set', 'r_a=0.3'], 'r_a=0.3'),
    ('set', ['stability', '--set', 'm_C=1', '--set', 'm_C=2'], 'm_C given twice'),
    ('set', ['simulate', '--case', '1', '--speed', '1', '--set', 'K=0'], 'K=0'),
    ('set', ['chart', '--param', 'foo=1,2'], "'foo'"),
    ('set', ['chart', '--param', 'c_A=-1,0.01'], 'c_A=-1'),
    ('set', ['chart', '--param', 'mu_theta=0.01,abc'], "'abc'"),
    ('set', ['chart', '--param', 'peak=inf'], 'peak=inf'),
    # --- values that contradict each other
    ('cross', ['simulate', '--case', '1', '--speed', '1', '--duration', '1', '--hit-time', '2'],
     'hit_time=2'),
    ('cross', ['run', '--duration', '5', '--fire-at', '1', '6'], 'fire_at=6'),
    ('cross', ['chart', '--duration', '5'], 'duration=5'),
    ('usage', ['chart', '--eccentric-lengths', '0.02', '--scheduler', 'nonsense'],
     "'nonsense'"),
    # --- choices and missing arguments
    ('usage', ['run', '--without', 'foo'], "'foo'"),
    ('usage', ['simulate', '--case', '1'], '--speed'),
    ('usage', ['run', '--fire-at'], '--fire-at'),
    ('usage', ['nosuchcommand'], "'nosuchcommand'"),
    ('usage', ['stability', '--no-such-option'], '--no-such-option'),
    # --- output paths: a file in place of a folder, below a file, unwritable, existing
    ('output', ['run', '--bag-dir', '{file}'], "'{file}'"),
    ('output', ['run', '--bag-dir', '{file}/bags'], "'{file}/bags'"),
    ('output', ['run', '--bag-dir', '{ro}/bags'], "'{ro}/bags'"),
    ('output', ['run', '--no-record', '--log-dir', '{file}'], "'{file}'"),
    ('output', ['run', '--no-record', '--log-dir', '{ro}'], "'{ro}'"),
    ('output', ['run', '--no-record', '--log-dir', '{logs}'], 'caster_sim.log'),
    ('output', ['occurrence', '--out', '{file}'], "'{file}'"),
    ('output', ['occurrence', '--out', '{ro}/occ'], "'{ro}/occ'"),
    ('output', ['chart', '--out', '{file}/chart'], "'{file}/chart'"),
    ('output', ['chart', '--out', '{ro}'], "'{ro}'"),
    ('output', ['chart', '--cache-dir', '{file}'], "'{file}'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', '{file}/a.png'],
     "'{file}/a.png'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', '{ro}/a.png'],
     "'{ro}/a.png'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', '{plot}'], "'{plot}'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', '{dir}'], "'{dir}'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', 'a.xyz'], "'a.xyz'"),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', 'plot'], "'plot'"),
    ('output', ['chart', '--out', ''], "''"),
    ('output', ['report', '--out', '{notes}'], "'{notes}'"),
    ('output', ['report', '--out', '{dir}'], "'{dir}'"),
    ('output', ['report', '--out', '{ro}/report.md'], "'{ro}/report.md'"),
    ('output', ['report', '--out', '{file}/report.md'], "'{file}/report.md'"),
    # its own earlier report is accepted: the error is the next argument's
    ('output', ['report', '--out', '{own}', '--bench-json', '{missing}'], "'{missing}'"),
    # --- input files: missing, a folder, garbage, the wrong JSON
    ('input', ['report', '--bench-json', '{missing}'], "'{missing}'"),
    ('input', ['report', '--bench-json', '{dir}'], "'{dir}'"),
    ('input', ['report', '--bench-json', '{garbage}'], "'{garbage}'"),
    ('input', ['report', '--bench-json', '{notlist}'], "'{notlist}'"),
    ('input', ['report', '--bench-json', '{ints}'], "'{ints}'"),
    # --- the rig, identification, calibration and design commands: refused while parsing
    ('number', ['rig', '--real-time-factor', '0'], 'real_time_factor=0'),
    ('number', ['rig', '--real-time-factor', 'x'], "real_time_factor='x'"),
    ('number', ['rig', '--max-swing', 'nan'], 'max_swing=nan'),
    ('number', ['rig', '--max-swing', '-5'], 'max_swing=-5'),
    ('number', ['identify', '{missing}', '--window', '1'], 'window=1'),
    ('number', ['identify', '{missing}', '--window', '0'], 'window=0'),
    ('number', ['calibrate', '{missing}', '--fit', 'K_Ay', '--speed', '20'], 'speed=20'),
    ('number', ['calibrate', '{missing}', '--fit', 'K_Ay', '--speed', 'fast'],
     "speed='fast'"),
    ('number', ['calibrate', '{missing}', '--fit', 'K_Ay', '--speed', '1', '--window',
                '0.1'], 'window=0.1'),
    ('number', ['fitperf', '--repeats', '0'], 'repeats=0'),
    ('number', ['fitperf', '--repeats', '2.5'], "repeats='2.5'"),
    ('number', ['design', '--safe-speed', '--resolution', '1'], 'resolution=1'),
    ('number', ['design', '--vary', 'e=0:1', '--max-speed', 'inf'], 'max-speed=inf'),
    ('number', ['design', '--safe-speed', '--workers', '0'], 'workers=0'),
    ('number', ['cycle', '--speed', '99'], 'speed=99'),
    ('case', ['design', '--safe-speed', '--case', '9'], 'case=9'),
    ('case', ['design', '--safe-speed', '--case', 'x'], "case='x'"),
    ('set', ['rig', '--set', 'accel_noise_std=101'], 'accel_noise_std=101'),
    ('set', ['rig', '--set', 'gyro_noise_std=nan'], 'gyro_noise_std=nan'),
    ('set', ['rig', '--set', 'noise_seed=1.5'], 'noise_seed=1.5'),
    ('set', ['rig', '--set', 'foo=1'], "'foo=1'"),
    ('set', ['identify', '{missing}', '--set', 'l_P=-1'], 'l_P=-1'),
    ('set', ['identify', '{missing}', '--set', 'c_A=1'], "'c_A=1'"),
]

# (package, executable, --ros-args, what the one line must name: value and limit)
NODE_ROWS = [
    ('caster_sim', 'sim_node', ['-p', 'm_C:=-1.0'], ('-1.0', '100.0')),
    ('caster_sim', 'sim_node', ['-p', 'real_time_factor:=.nan'], ('nan', '100.0')),
    ('caster_sim', 'sim_node', ['--params-file', '{badparams}'], ('-1.0', '100.0')),
    ('caster_bench', 'treadmill_node', ['-p', 'speed:=99.0'], ('99.0', '15.0')),
    ('caster_bench', 'pendulum_node', ['-p', 'peak_force:=.nan'], ('nan', '10000.0')),
    ('caster_bench', 'detector_node', ['-p', 'window:=-1.0'], ('-1.0', '10.0')),
    ('caster_bench', 'detector_node', ['-p', 'threshold:=abc'], ('abc', 'DOUBLE')),
    ('caster_bench', 'recorder_node', ['-p', 'flush_period:=0.0'], ('0.0', '0.01')),
    ('caster_bench', 'recorder_node', ['-p', 'flush_period:=.nan'], ('nan', '0.01')),
    ('caster_bench', 'recorder_node', ['-p', 'queue_depth:=0'], ('0', 'Min: 1')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:={file}'],
     ("'{file}'", 'not a directory')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:={ro}'], ("'{ro}'", 'not writable')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:=.', '-p', 'bag_name:={dir}'],
     ('{dir}', 'never overwritten')),
]

# Parameter files and -p values that rcl would take without a word: a later value of another
# type is dropped for the earlier one, a misspelt name kept undeclared.
# `run` checks its --params-file before it starts anything; a node checks its own.
ROWS += [
    ('params', ['run', '--params-file', '{heavy}'],
     "m_C='heavy' (a string): m_C of /caster_sim takes a double in (0, 100] kg"),
    ('params', ['run', '--params-file', '{null}'], "m_C='null' (a string)"),
    ('params', ['run', '--params-file', '{list}'], 'm_C=[1, 2] (an int[])'),
    ('params', ['run', '--params-file', '{misspelt}'],
     "m_c=1.0 is not a parameter of any node of the bench; did you mean 'm_C'?"),
    ('params', ['run', '--params-file', '{badsection}'], 'section [treadmil] is for no node'),
    ('params', ['run', '--params-file', '{badparams}'],
     '/caster_sim refuses m_C=-1.0: m_C=-1 kg is outside the allowed range (0, 100] kg'),
    ('params', ['run', '--params-file', '{ownsection}'],
     "spead=1.0 is not a parameter of /treadmill; did you mean 'speed'?"),
    ('params', ['run', '--params-file', '{defaults}', '--params-file', '{flag}'],
     "publish_clock='maybe' (a string): publish_clock of /caster_sim takes a bool"),
]
NODE_ROWS += [
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{heavy}'],
     ("m_C='heavy'", 'double in (0, 100] kg')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{null}'],
     ("m_C='null'", 'double')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{list}'],
     ('m_C=[1, 2]', 'double')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file',
                                '{misspelt}'], ('m_c=1.0', "did you mean 'm_C'")),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '-p', 'm_C:=heavy'],
     ("-p: m_C='heavy'", 'double')),
    ('caster_sim', 'sim_node', ['-p', 'case:=1.5'], ('case=1.5', 'int in [1, 7]')),
    ('caster_bench', 'treadmill_node', ['--params-file', '{ownsection}'],
     ('spead=1.0', "not a parameter of /treadmill; did you mean 'speed'")),
    ('caster_bench', 'pendulum_node', ['-p', 'direction:=up'], ("direction='up'", 'int')),
    ('caster_bench', 'recorder_node', ['-p', 'topics:=7'], ('topics=7', 'string[]')),
]


@pytest.mark.parametrize('package,name', [('caster_sim', 'sim_node'),
                                          ('caster_bench', 'recorder_node')])
def test_node_garbage_params_file_one_line_exit_2(ros_env, tmp_path, package, name):
    garbage = tmp_path / 'garbage.yaml'
    garbage.write_text('/**: [ros__parameters\n')
    r = subprocess.run([executable(package, name), '--ros-args', '--params-file',
                        str(garbage)], env=ros_env, capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode == 2 and 'Traceback' not in out, out
    assert [line for line in out.splitlines() if line.strip()] == [out.strip()], out
    assert ': invalid arguments: ' in out and str(garbage) in out, out
    assert sorted(p.name for p in tmp_path.iterdir()) == ['garbage.yaml']


def _unwritable(folder: Path) -> bool:
    """Make ``folder`` unwritable (also for root); False if this system cannot."""
    if os.geteuid() == 0:
        if subprocess.run(['chattr', '+i', str(folder)], capture_output=True).returncode:
            return False
    else:
        folder.chmod(0o555)
    probe = folder / 'probe'
    try:
        probe.touch()
    except OSError:
        return True
    probe.unlink()
    return False


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    """Return a folder with the files the rows point at, and what stands for each placeholder."""
    root = tmp_path_factory.mktemp('bad_input')
    (root / 'a_file').write_text('a user file, not a folder\n')
    (root / 'plot.png').write_bytes(b'\x89PNG a plot the user keeps')
    (root / 'notes.md').write_text('# my own notes, not a generated report\n')
    (root / 'report.md').write_text('# Reproduction\n\nGenerated by `caster-bench report`; '
                                    'do not edit by hand.\n')
    (root / 'logs').mkdir()
    (root / 'logs' / 'caster_sim.log').write_text('the log of an earlier run\n')
    (root / 'empty_dir').mkdir()
    (root / 'garbage.json').write_bytes(bytes(range(256)))
    (root / 'notlist.json').write_text('{"case": 1}')
    (root / 'ints.json').write_text('[1, 2]')
    (root / 'bad_params.yaml').write_text('/**:\n  ros__parameters:\n    m_C: -1.0\n')
    files = {'heavy': '/**:\n  ros__parameters:\n    m_C: "heavy"\n',
             'null': '/**:\n  ros__parameters:\n    m_C: null\n',
             'list': 'caster_sim:\n  ros__parameters:\n    m_C: [1, 2]\n',
             'misspelt': '/**:\n  ros__parameters:\n    m_c: 1.0\n',
             'badsection': 'treadmil:\n  ros__parameters:\n    speed: 1.0\n',
             'ownsection': '/treadmill:\n  ros__parameters:\n    spead: 1.0\n',
             'flag': '/**:\n  ros__parameters:\n    publish_clock: maybe\n'}
    for key, text in files.items():
        (root / f'{key}.yaml').write_text(text)
    from ament_index_python.packages import get_package_share_directory
    defaults = os.path.join(get_package_share_directory('caster_sim'), 'config', 'defaults.yaml')
    ro = root / 'read_only'
    ro.mkdir()
    places = {'file': 'a_file', 'plot': 'plot.png', 'notes': 'notes.md', 'own': 'report.md',
              'logs': 'logs',
              'dir': 'empty_dir', 'garbage': 'garbage.json', 'notlist': 'notlist.json',
              'ints': 'ints.json', 'missing': 'no_such.json', 'badparams': 'bad_params.yaml',
              'ro': 'read_only' if _unwritable(ro) else None, 'defaults': defaults,
              **{key: f'{key}.yaml' for key in files}}
    yield root, places
    if os.geteuid() == 0:
        subprocess.run(['chattr', '-i', str(ro)], check=False)
    ro.chmod(0o755)


def _snapshot(root: Path) -> dict[str, str]:
    """Every entry below ``root``: a file's sha256, 'dir' for a folder."""
    out = {}
    for path in sorted(root.rglob('*')):
        rel = str(path.relative_to(root))
        out[rel] = 'dir' if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _fill(text: str, places: dict) -> str:
    for key, value in places.items():
        if '{' + key + '}' in text:
            if value is None:
                pytest.skip(f'cannot make an unwritable folder here for {{{key}}}')
            text = text.replace('{' + key + '}', value)
    return text


@pytest.mark.parametrize('kind, args, needle', ROWS,
                         ids=[f'{k}:{" ".join(a)}' for k, a, _ in ROWS])
def test_bad_input_one_line_exit_2_nothing_lost(scratch, cli_env, kind, args, needle):
    root, places = scratch
    args = [_fill(a, places) for a in args]
    needle = _fill(needle, places)
    env = dict(cli_env, XDG_CACHE_HOME=str(root / 'cache'))   # a cache would show up too
    before = _snapshot(root)
    r = subprocess.run(['caster-bench', *args], cwd=root, env=env, capture_output=True,
                       text=True, timeout=120)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stderr + r.stdout, r.stderr
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith('caster-bench') and 'error:' in lines[0], lines[0]
    assert needle in lines[0], lines[0]
    assert _snapshot(root) == before      # nothing written, changed or removed


def test_cache_folder_below_a_file_one_line_exit_2(scratch, cli_env):
    """The cache folder from $XDG_CACHE_HOME is checked like a --cache-dir."""
    root, places = scratch
    env = dict(cli_env, XDG_CACHE_HOME=str(root / places['file']))
    before = _snapshot(root)
    r = subprocess.run(['caster-bench', 'chart', '--eccentric-lengths', '0.02', '--speeds',
                        '0.5,1', '--quiet', '--out', 'chart'], cwd=root, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
    assert r.stderr.count('\n') == 1 and places['file'] in r.stderr, r.stderr
    assert _snapshot(root) == before


@pytest.mark.parametrize('package, name, ros_args, named', NODE_ROWS,
                         ids=[f'{n}:{" ".join(a)}' for _, n, a, _ in NODE_ROWS])
def test_node_bad_parameter_one_line_exit_2(scratch, ros_env, package, name, ros_args, named):
    root, places = scratch
    args = [_fill(a, places) for a in ros_args]
    before = _snapshot(root)
    r = subprocess.run([executable(package, name), '--ros-args', *args], cwd=root,
                       env=ros_env, capture_output=True, text=True, timeout=60)
    out = r.stdout + r.stderr
    lines = [line for line in out.splitlines() if line.strip()]
    assert r.returncode == 2, (r.returncode, out)
    assert 'Traceback' not in out, out
    assert len(lines) == 1, out
    for text in named:
        assert _fill(text, places) in lines[0], lines[0]
    assert _snapshot(root) == before
