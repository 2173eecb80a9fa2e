"""Every kind of bad input to `caster-bench` and to the nodes: one line, exit 2, nothing lost.

Each row runs `caster-bench ARGS` in a scratch folder of hostile files (tests/cli/_hostile.py)
and checks: exit code 2, exactly one line on stderr that names the offending value, no
traceback, no hang (every row has a timeout far above its cost), no process left behind,
and no file of the folder created, changed or removed. The rows run in one preloaded process
that forks a child per row (tests/cli/_forkrun.py: the child is what the console script
would be, stdin/stdout/stderr and all); :func:`test_the_console_script_says_the_same`
runs a sample of rows through the installed executable too. No row starts a node (the
nodes' own rows are in test_bad_node_input.py).

The kinds are those of the closing notes' tables; :data:`ROWS` is the table.
"""

from __future__ import annotations

import subprocess

import pytest

from tests.cli._hostile import LONG, fill, snapshot

# scheduled first (conftest.py): several hundred rows, a fork of one preloaded process each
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
    ('list', ['occurrence', '--speeds', '1,,2'], "speeds='1,,2': an empty entry"),
    ('list', ['occurrence', '--speeds', '1,2,'], "speeds='1,2,': an empty entry"),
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


# Rows of the second round: the hostile files, paths and options found since, and the
# adversarial pass over every command.
MAP = ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=20000:50000', '--no-plot', '--out', 'mapdir']
DESIGN = ['design', '--safe-speed', '--linear-only']
CAL = ['--case', '1', '--speed', '2', '--fit', 'K_Ay']
ROWS += [
    # --- input files: the same hostile files for every option that reads one
    *[('input file', [*cmd, opt, '{' + f + '}'], needle)
      for cmd, opt in ((DESIGN, '--params'), (['calibrate', '{missing}', *CAL], '--params'),
                       (MAP, '--params'), (DESIGN, '--mass-table'),
                       (['run', '--no-record'], '--params-file'), (['report'], '--bench-json'))
      for f, needle in (('missing', 'no such file'), ('fifo', 'is a FIFO'),
                        ('dir', 'is a folder'), ('zero', 'is a character device'))],
    *[('params file', [*cmd, '--params', '{' + f + '}'], needle)
      for cmd in (DESIGN, ['calibrate', '{missing}', *CAL], MAP)
      for f, needle in (('p_binary', 'not a text file'), ('p_utf16', 'not a'),
                        ('p_nul', 'a NUL byte'), ('p_empty', 'no "/**:"'),
                        ('p_bomb', 'alias bomb'), ('p_deep', 'nested more than 64'),
                        ('p_digits', 'more than 4300 digits'),
                        ('p_int4000', 'is not a number'), ('p_huge', 'larger than the limit'),
                        ('p_garbage', 'not valid YAML at line'), ('p_nosection', 'no "/**:"'),
                        ('p_list', 'no "/**:"'), ('p_true', 'm_C=True is a boolean'),
                        ('p_string', "m_C='heavy' is not a number"),
                        ('p_seq', 'm_C=[1, 2] is not a number'),
                        ('p_null', 'm_C=None is not a number'), ('p_nan', 'm_C=nan'),
                        ('p_inf', 'K=inf'), ('p_negative', 'W=-57.7'),
                        ('p_python', 'could not determine a constructor'),
                        ('p_dupkey', 'not valid YAML at line'))],
    *[('params file', ['run', '--no-record', '--params-file', '{' + f + '}'], needle)
      for f, needle in (('p_binary', 'not a text file'), ('p_bomb', 'alias bomb'),
                        ('p_deep', 'nested more than 64'), ('p_huge', 'larger than the limit'),
                        ('p_garbage', 'not valid YAML at line'),
                        ('p_list', 'not a parameter file'),
                        ('p_empty', 'not a parameter file'), ('p_digits', '4300 digits'))],
    *[('params file', [*cmd, '--params', '{' + f + '}'], needle)
      for cmd in (DESIGN, MAP)
      for f, needle in (('p_case9', 'case=9'), ('p_casetrue', 'case=True'),
                        ('p_case15', 'case=1.5'))],
    *[('mass table', [*DESIGN, '--mass-table', '{' + f + '}'], needle)
      for f, needle in (('m_binary', 'not a text file'), ('m_empty', 'at least 3 rows'),
                        ('m_header', 'at least 3 rows'), ('m_field', 'field larger'),
                        ('m_text', "r_a='abc' is not a number"), ('m_nan', 'r_a=nan'),
                        ('m_negative', 'I_C=-0.00045'), ('m_two', 'got 2'),
                        ('m_order', 'must differ and increase'),
                        ('m_columns', 'needs numbers in the columns'),
                        ('m_huge', 'larger than the limit'))],
    *[('record', ['calibrate', '{' + f + '}', *CAL], needle)
      for f, needle in (('r_binary', 'not a text file'), ('r_empty', 'missing column'),
                        ('r_header', '0 samples'), ('r_field', 'field larger'),
                        ('r_gap', 'samples are missing in the fitted last 4 s'),
                        ('r_uneven', 'the time step is not uniform'),
                        ('r_header2', 'repeats the header'), ('r_dupcol', 'time_s twice'),
                        ('r_nan', 'is not finite'), ('r_inf', 'is not finite'),
                        ('r_back', 'does not increase'), ('r_text', "'0.0,fast'"),
                        ('r_column', 'missing column'), ('r_short', '50 samples'),
                        ('r_slow', 'outside [1e-05, 0.01] s'), ('r_fast', 'too short'),
                        ('r_brief', 'too short'), ('r_lowrate', 'too slowly'),
                        ('r_flat', 'no sustained shimmy'), ('fifo', 'not a bag'),
                        ('dir', 'not a bag'), ('missing', 'no such bag'),
                        ('zero', 'not a bag'), ('fifobag', 'no .mcap files'))],
    *[('bench json', ['report', '--bench-json', '{' + f + '}'], needle)
      for f, needle in (('b_negative', 'occurrence_speed_mps=-5'), ('b_case99', 'case=99'),
                        ('b_casetrue', 'case=True'), ('b_casetext', "case='1'"),
                        ('b_casefloat', 'case=1.0'), ('b_nan', 'NaN is not a JSON number'),
                        ('b_infinity', 'Infinity is not a JSON number'),
                        ('b_1e999', 'too large'), ('b_nocase', "has no 'case'"),
                        ('b_nospeed', "has no 'occurrence_speed_mps'"),
                        ('b_twice', 'case 1 is given twice'),
                        ('b_text', "occurrence_speed_mps='fast'"),
                        ('b_bool', 'occurrence_speed_mps=True'),
                        ('b_fast', 'occurrence_speed_mps=99'), ('b_deep', 'nested too deeply'),
                        ('b_empty', 'one object per case'), ('b_object', 'one object per case'),
                        ('b_null', 'one object per case'), ('b_entry', 'entry 0 is int'),
                        ('b_e', 'eccentric_length_m=0.05'), ('b_digits', '4300 digits'),
                        ('b_huge', 'larger than the limit'), ('b_trailing', 'Extra data'))],
    # --- output paths: checked before the work; the user's own files never replaced
    *[('output', [*cmd, opt, path], needle)
      for cmd, opt in ((['analyze', '{missing}'], '--plot'),
                       (['identify', '{missing}'], '--plot'), (DESIGN, '--plot'),
                       (['rig'], '--bag-dir'), (['chart'], '--out'), (['chart'], '--cache-dir'),
                       (['occurrence'], '--out'), (['run'], '--bag-dir'))
      for path, needle in (('{file}', 'is a file, not a folder'),
                           ('{file}/sub', 'lies below the file'),
                           ('{ro}/sub', 'is not writable'), ('', "'' is not a path"),
                           (LONG, 'more than the limit 255'),
                           ('{fifo}', 'is a file, not a folder'))],
    *[('output', [*cmd, opt, path], needle)
      for cmd, opt in ((['simulate', '--case', '1', '--speed', '1'], '--plot'),
                       (['simulate', '--case', '1', '--speed', '1'], '--csv'),
                       (['identify', '{missing}'], '--write-params'),
                       (['calibrate', '{missing}', *CAL], '--write-params'),
                       (['damper', '--delay-study'], '--plot'), (['report'], '--out'))
      for path, needle in (('{plot}', 'exists already'), ('{dirpng}', 'is a folder'),
                           ('{file}/x.png', 'lies below the file'),
                           ('{ro}/x.png', 'is not writable'), ('', "'' is not a path"),
                           (LONG + '.png', 'more than the limit 255'),
                           ('{fifopng}', 'exists already'))],
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', '{file}'],
     'must end in .png, .pdf, .svg'),
    ('output', ['report', '--out', '{notes}'], 'exists already'),
    ('output', ['recover', '{missing}', '-o', ''], "'' is not a path"),
    ('output', ['recover', '{missing}', '-o', LONG], 'more than the limit 255'),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', 'same.png', '--csv',
                'same.png'], '--plot and --csv name the same file'),
    ('output', ['simulate', '--case', '1', '--speed', '1', '--plot', 'a/../same.png', '--csv',
                'same.png'], 'name the same file'),
    ('output', ['calibrate', '{r_gap}', *CAL, '--write-params', '{r_gap}'], 'exists already'),
    ('user file', ['analyze', '{missing}', '--plot', '{mine}'], 'hit_01.png'),
    ('user file', ['identify', '{missing}', '--plot', '{mine}'], 'identify_free_decay.png'),
    ('user file', [*DESIGN, '--plot', '{mine}'], 'design_sensitivity.png'),
    ('user file', ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '2', '--linear-only',
                   '--plot', '{mine}'], 'design_vary.png'),
    ('user file', ['chart', '--eccentric-lengths', '0.02', '--speeds', '1', '--out', '{mine}'],
     'chart.json'),
    ('user file', ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=20000:50000', '--out', '{mine}',
                   '--no-plot'], 'map.json'),
    ('user file', ['occurrence', '--out', '{mine}'], 'occurrence.csv'),
    ('user file', ['report', '--out', '{minefig}/report.md'], 'fig13_occurrence_speed.png'),
    # --- options that would be dropped or ignored (item 13 and the pass over every command)
    ('set twice', [*DESIGN, '--set', 'e=0.03', '--set', 'e=0.04'], 'e given twice'),
    ('set twice', [*DESIGN, '--set', 'c_A=0.01', '--set', 'c_A=0.01'], 'c_A given twice'),
    ('set twice', ['rig', '--set', 'm_P=1', '--set', 'm_P=2'], 'm_P given twice'),
    ('set twice', ['identify', '{missing}', '--set', 'l_P=0.3', '--set', 'l_P=0.4'],
     'l_P given twice'),
    ('set twice', [*MAP, '--set', 'W=50', '--set', 'W=60'], 'W given twice'),
    ('set twice', ['simulate', '--case', '1', '--speed', '1', '--set', 'K=1e4', '--set',
                   'K=2e4'], 'K given twice'),
    ('ignored', [*MAP, '--eccentric-lengths', '0.02'], '--eccentric-lengths is not used'),
    ('ignored', [*MAP, '--param', 'mu_S=0.3,0.4'], '--param is not used'),
    ('ignored', [*MAP, '--speeds', '1,2'], '--speeds is not used'),
    ('ignored', [*MAP, '--resolution', '0.05'], '--resolution is not used'),
    ('ignored', [*MAP, '--duration', '20'], '--duration is not used'),
    ('ignored', [*MAP, '--no-persistence'], '--no-persistence is not used'),
    ('ignored', [*MAP, '--damper-gain', '0.01'], '--damper-gain is not used'),
    ('ignored', [*MAP, '--samples', '3'], '--samples needs --speed'),
    ('ignored', ['chart', '--x', 'c_A=0.01:0.02', '--y', 'speed=0.5:5', '--speed', '2'],
     '--speed is not used when an axis is the speed'),
    ('ignored', ['chart', '--case', '2'], '--case is not used without a map'),
    ('ignored', ['chart', '--points', '50'], '--points is not used without a map'),
    ('ignored', ['chart', '--speed', '2'], '--speed is not used without a map'),
    ('ignored', ['chart', '--set', 'c_A=0.01'], '--set is not used without a map'),
    ('ignored', ['chart', '--mass-table', '{m_two}'], '--mass-table is not used'),
    ('ignored', ['chart', '--benchmark-dask', '100', '--speeds', '1,2'],
     '--speeds is not used by --benchmark-dask'),
    ('ignored', ['design', '--safe-speed', '--resolution', '0.05'], '--resolution is not used'),
    ('ignored', ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '2', '--sensitivity',
                 'c_A'], '--sensitivity is not used'),
    ('ignored', [*DESIGN, '--workers', '2'], '--workers is not used with --linear-only'),
    ('ignored', [*DESIGN, '--no-cache'], '--no-cache is not used with --linear-only'),
    ('ignored', ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '2', '--linear-only',
                 '--benchmark'], '--benchmark is not used with --linear-only'),
    ('ignored', ['design', '--safe-speed', '--workers', '2', '--scheduler', 'tcp://x:1'],
     '--workers and --scheduler'),
    ('ignored', ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '2', '--benchmark',
                 '--plot', 'p'], '--plot is not used by --benchmark'),
    ('ignored', ['damper', '--benchmark', '--delay-study'], '--delay-study and --benchmark'),
    ('ignored', ['damper', '--delay-study', '--offline'], '--delay-study and --offline'),
    ('ignored', ['damper', '--benchmark', '--offline'], '--benchmark and --offline'),
    ('ignored', ['damper', '--delay-study', '--resolution', '0.05'],
     '--resolution is not used by --delay-study'),
    ('ignored', ['damper', '--benchmark', '--workers', '2'], '--workers is not used'),
    ('ignored', ['damper', '--delay-study', '--gains', '0.01,0.02'], 'takes one gain'),
    ('ignored', ['damper', '--benchmark', '--gains', '0'], 'its gain must be > 0'),
    ('ignored', ['damper', '--offline', '--real-time-factor', '2'],
     '--real-time-factor is not used by --offline'),
    ('ignored', ['damper', '--workers', '2'], '--workers is not used on the bench'),
    ('ignored', ['run', '--json'], '--json is the output of --benchmark'),
    ('ignored', ['run', '--no-record', '--bag-dir', 'b'], '--bag-dir is not used'),
    ('ignored', ['run', '--without', 'mcap_recorder', '--bag-dir', 'b'],
     '--bag-dir is not used'),
    ('ignored', ['fire', '--verdict-timeout', '5'], '--verdict-timeout is not used'),
    ('list', ['chart', '--speeds', '0.5:1:1'], 'N=1 is outside [2, 10000]'),
    ('list', ['chart', '--speeds', '0.5:1:1000000000'], 'N=1000000000 is outside'),
    ('list', ['chart', '--speeds', '0.5:1:0'], 'N=0'),
    ('list', ['chart', '--speeds', '0.5:0.5:3'], 'STOP=0.5 must be above START=0.5'),
    ('list', ['chart', '--speeds', '1:inf:3'], 'must be finite'),
    ('list', ['chart', '--speeds', 'nan:1:3'], 'must be finite'),
    ('list', ['chart', '--eccentric-lengths', '0.02:0.03:1'], 'N=1'),
    ('list', ['chart', '--speeds', ','.join(['1'] * 20000)], '20000 values'),
    ('list', ['design', '--safe-speed', '--sensitivity', ''], '--sensitivity'),
    ('list', ['design', '--safe-speed', '--sensitivity', 'c_A,c_A'], 'named twice'),
    ('list', ['design', '--safe-speed', '--sensitivity', 'c_A,'], 'an empty name'),
    ('list', ['design', '--safe-speed', '--sensitivity', 'foo'], "'foo'"),
    ('list', ['damper', '--gains', '0.01,,0.02', '--offline'], 'an empty entry'),
    ('list', ['damper', '--gains', '0.01,0.01', '--offline'], 'given twice'),
    ('list', ['calibrate', '{missing}', '--case', '1', '--speed', '2', '--fit', ''],
     '--fit'),
    ('list', ['calibrate', '{missing}', '--case', '1', '--speed', '2', '--fit', 'K_Ay,K_Ay'],
     'named twice'),
    ('list', ['calibrate', '{missing}', '--case', '1', '--speed', '2', '--fit', 'K_Ay,,mu_S'],
     '--fit'),
    ('list', ['calibrate', '{missing}', '--case', '1', '--speed', '2', '--fit', 'foo'],
     "unknown parameter 'foo'"),
    # --- messages name the value exactly (never rounded into the range)
    ('exact', ['damper', '--gains', '100.0001', '--offline'], 'gain=100.0001'),
    ('exact', ['rig', '--set', 'noise_seed=2147483648'], 'noise_seed=2147483648 is outside'),
    ('exact', ['rig', '--set', 'noise_seed=2147483648'], '2147483647]'),
    ('exact', ['simulate', '--case', '1', '--speed', '15.0000001'], 'speed=15.0000001'),
    ('exact', ['simulate', '--case', '1', '--speed', '0.0499999'], 'speed=0.0499999'),
    ('exact', ['stability', '--set', 'K_Ay=1000000000.5'], 'K_Ay=1000000000.5'),
    ('exact', ['stability', '--set', 'm_C=' + '9' * 400], "m_C='9999999999"),
    ('exact', ['stability', '--set', 'm_C=True'], "m_C='True'"),
    ('exact', ['rig', '--set', 'imu_rate_hz=9.99'], 'imu_rate_hz=9.99'),
    ('exact', ['analyze', '{missing}', '--window', '20'], 'window=20 s must be shorter than'),
    ('exact', ['analyze', '{missing}', '--window', '10'], 'must be shorter than duration=10'),
    ('number', ['analyze', '{missing}', '--threshold', 'nan'], 'threshold=nan'),
    ('number', ['analyze', '{missing}', '--duration', '0'], 'duration=0'),
    ('number', ['analyze', '{missing}', '--window', '-1'], 'window=-1'),
    ('number', ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=1:2', '--points', 'x'],
     "points='x'"),
    ('number', ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=1:2', '--samples', '-1'],
     'samples=-1'),
    ('number', ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=1:2', '--speed', 'nan'],
     'speed=nan'),
    ('number', ['design', '--vary', 'c_A=0.02:0.0199999999', '--max-speed', '2'],
     'HI=0.0199999999 must be above LO=0.02'),
    ('list', ['chart', '--speeds', '1:0.9999999:3'], 'STOP=0.9999999 must be above START=1'),
    ('number', ['perf', '--speed-factor', '1e400'], "speed_factor='1e400' is beyond"),
    ('number', ['fitperf', '--repeats', '99999999999999999999999'], 'repeats='),
    ('number', ['cycle', '--case', '1', '--speed', '-0'], 'speed=-0'),
    ('number', ['chart', '--workers', '1000000'], 'workers=1e+06 is outside'),
    ('number', ['design', '--safe-speed', '--workers', '100000'], 'workers=100000'),
    ('number', ['damper', '--offline', '--workers', '100000'], 'workers=100000'),
    ('usage', ['chart', '--scheduler', ''], "--scheduler ''"),
    ('usage', ['design', '--safe-speed', '--scheduler', ' '], "--scheduler ''"),
    ('list', ['perf', '--cases', '1,1'], 'case 1 is given twice'),
    ('list', ['perf', '--baseline-cases', '4,7,4'], 'case 4 is given twice'),
    ('list', ['perf', '--cases', ','], 'names no case'),
    ('usage', [], 'COMMAND'),
    ('twice', ['simulate', '--case', '1', '--speed', '1', '--speed', '2'], '--speed given twice'),
    ('twice', ['simulate', '--case', '1', '--case', '2', '--speed', '1'], '--case given twice'),
    ('twice', ['run', '--fire-at', '1', '--fire-at', '2'], '--fire-at given twice'),
    ('twice', ['chart', '--out', 'a', '--out', 'b'], '--out given twice'),
    ('twice', ['recover', '{missing}', '-o', 'a', '--output', 'b'], '--output given twice'),
    ('twice', ['design', '--vary', 'c_A=0:1', '--vary', 'K=1:2', '--max-speed', '2'],
     '--vary given twice'),
    ('twice', ['report', '--bench-json', '{missing}', '--bench-json', '{missing}'],
     "'no_such.json'"),
    *[('bag', [cmd, '{' + f + '}'], needle)
      for cmd in ('info', 'analyze', 'recover')
      for f, needle in (('missing', 'no such bag'),
                        ('fifo', 'not a directory' if cmd == 'recover' else 'not a bag directory'),
                        ('zero', 'not a directory' if cmd == 'recover' else 'not a bag directory'),
                        ('dir', 'no .mcap files'), ('fifobag', 'no .mcap files'))],
    *[('bag', [cmd, '{' + f + '}'], 'not an MCAP file')
      for cmd in ('info', 'analyze') for f in ('file', 'p_binary')],
    ('bag', ['recover', '{file}'], 'not a directory'),
    ('bag', ['identify', '{fifo}'], 'not a readable bag'),
    ('bag', ['identify', '{dir}'], 'not a readable bag'),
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

# Rows of the options merged since: the damper on the bench (run, occurrence), the design
# under uncertainty (design, chart maps), the damper-measured bench file of report.
SAFE_U = ['design', '--safe-speed', '--linear-only', '--uncertain', 'c_A=0.0139:0.002']
VARY_U = ['design', '--vary', 'e=0.02:0.05', '--max-speed', '1', '--linear-only',
          '--uncertain', 'c_A=0.0139:0.002']
MAP_U = ['chart', '--x', 'e=0.02:0.05', '--y', 'speed=0.2:3', '--uncertain',
         'c_A=0.0139:0.002', '--samples', '0', '--no-plot', '--out', 'pmap']
ROWS += [
    ('damper', ['run', '--damper', 'nan'], 'gain=nan is not finite'),
    ('damper', ['run', '--damper', '100.0001'], 'gain=100.0001'),
    ('damper', ['run', '--yaw-gain', '1'], '--yaw-gain 1 is a gain of the damper'),
    ('damper', ['run', '--loop-delay', '0.0500001'], 'loop_delay_s=0.0500001 s is outside'),
    ('damper', ['run', '--loop-delay', '-1'], 'loop_delay_s=-1 s'),
    ('damper', ['run', '--damper', '0.01', '--damper', '0.02'], '--damper given twice'),
    ('damper', ['occurrence', '--damper', '-1'], 'gain=-1'),
    ('damper', ['occurrence', '--yaw-gain', '2'], "--yaw-gain 2 belongs to the damper's loop"),
    ('damper', ['occurrence', '--loop-delay', '0.0100001'], '--loop-delay 0.0100001 belongs'),
    ('damper', ['occurrence', '--damper', '0.01', '--yaw-gain', 'inf'], 'yaw_gain=inf'),
    ('damper', ['occurrence', '--damper', '0.01', '--out', '{mine}'], 'occurrence.csv'),
    ('bench json', ['report', '--bench-json', '{b_damper}'], 'with the swivel damper'),
    *[('uncertain', [*SAFE_U[:3], '--uncertain', text], needle)
      for text, needle in (('c_A=0.0139', 'must be NAME=MEAN:STD'),
                           ('c_A=0.0139:-1', 'STD=-1 must be > 0'),
                           ('c_A=0.0139:0', 'STD=0 must be > 0'),
                           ('c_A=foo:1', "MEAN='foo' is not a number"),
                           ('c_A=nan:0.001', 'MEAN=nan is not finite'),
                           ('foo=1:1', "unknown design variable 'foo'"),
                           ('c_A=weird:1:2', "unknown distribution 'weird'"),
                           ('c_A=uniform:0.02:0.01', 'HI=0.01 must be above LO=0.02'),
                           ('c_A=lognormal:-1:0.1', 'MEDIAN: c_A=-1 N*m*s/rad is outside'),
                           ('c_A=100.5:1', 'c_A=100.5 N*m*s/rad is outside'),
                           # its 40-sigma reach overflows a double: still the mass check
                           ('c_A=lognormal:0.0139:30', '38.4 % of the distribution lies'))],
    ('uncertain', [*SAFE_U, '--confidence', '1'], '--confidence=1 must lie strictly'),
    ('uncertain', [*SAFE_U, '--confidence', '1.0000000001'], '--confidence=1.0000000001 must'),
    ('uncertain', [*SAFE_U, '--confidence', '0'], '--confidence=0 must lie'),
    ('uncertain', [*SAFE_U, '--confidence', 'x'], "--confidence='x' is not a number"),
    ('uncertain', [*SAFE_U, '--mc-samples', '0'], 'mc-samples=0 is outside'),
    ('uncertain', [*SAFE_U, '--mc-samples', '10000001'], 'mc-samples=10000001'),
    ('uncertain', [*SAFE_U, '--mc-sim-samples', '1.5'], "mc-sim-samples='1.5'"),
    ('uncertain', [*SAFE_U, '--seed', '-1'], 'seed=-1 is outside'),
    ('uncertain', [*SAFE_U, '--seed', '1', '--seed', '2'], '--seed given twice'),
    *[('uncertain', [*DESIGN, opt, value], f'{opt} given without an uncertain variable')
      for opt, value in (('--confidence', '0.9'), ('--mc-samples', '100'),
                         ('--mc-sim-samples', '10'), ('--seed', '3'))],
    *[('uncertain from', [*DESIGN, '--uncertain-from', '{' + f + '}'], needle)
      for f, needle in (('missing', 'no such file'), ('fifo', 'is a FIFO'),
                        ('dir', 'is a folder'), ('zero', 'is a character device'),
                        ('p_binary', 'not a text file'), ('u_none', 'no 95 % intervals'),
                        ('u_list', 'no 95 % intervals'),
                        ('u_noci', 'the 95 % interval of c_A is None'),
                        ('u_outside', 'does not contain its value 0.0139'),
                        ('u_nan', 'NaN is not a JSON number'),
                        ('u_deep', 'nested too deeply'),
                        ('u_huge', 'larger than the limit 1 MiB'),
                        ('b_trailing', 'Extra data'))],
    ('uncertain', [*SAFE_U, '--benchmark', '--plot', 'p'], '--plot is not used by --benchmark'),
    ('uncertain', [*VARY_U[:5], '--uncertain', 'c_A=0.0139:0.002', '--benchmark'],
     '--benchmark with uncertain variables goes with --safe-speed'),
    ('uncertain', [*VARY_U, '--plot', '{mine}'], 'design_vary_uncertain.png'),
    ('uncertain', [*SAFE_U, '--plot', '{mine}'], 'design_safe_speed_uncertain.png'),
    ('uncertain', [*SAFE_U, '--plot', '{file}'], 'is a file, not a folder'),
    ('uncertain', [*SAFE_U, '--no-persistence'], '--no-persistence is not used with'),
    ('uncertain', ['design', '--safe-speed', '--benchmark'], 'add --uncertain'),
    ('uncertain', ['chart', '--uncertain', 'c_A=0.0139:0.002'], 'draws a probability map'),
    ('uncertain', ['chart', '--confidence', '0.9'], '--confidence is not used without a map'),
    ('uncertain', [*MAP_U, '--resolution', '0.05'],
     '--resolution is not used by a linear probability map'),
    ('uncertain', [*MAP_U, '--mc-sim-samples', '10'], '--mc-sim-samples is not used'),
    ('uncertain', [*MAP_U, '--benchmark'], 'goes with design --safe-speed'),
    ('uncertain', [*MAP_U, '--speeds', '1,2'], '--speeds is not used by the map'),
    ('uncertain', [*MAP_U, '--points', '1'], 'points=1 is outside'),
    ('uncertain', [*MAP_U[:-1], '{mine}'], 'probability_map.json'),
    ('uncertain', [*MAP_U[:-1], '{file}'], 'is a file, not a folder'),
    ('uncertain', [*MAP_U, '--uncertain-from', '{u_none}'], 'no 95 % intervals'),
    ('ignored', [*MAP, '--workers', '2'], '--workers is not used by a linear map'),
    ('ignored', [*MAP[:-3], '--benchmark', '--out', 'x'], '--out is not used by --benchmark'),
    ('ignored', ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '2', '--benchmark',
                 '--no-persistence'], '--no-persistence is not used by --vary --benchmark'),
]


def _row_ids(rows):
    return [f'{k}:{" ".join(a)[:90]}' for k, a, _ in rows]


def _one_line(r, needle):
    assert not r.timed_out, f'hung: killed after {r.seconds:.0f} s'
    assert not r.leftover, 'left processes behind'
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-4000:])
    assert 'Traceback' not in r.stderr + r.stdout, r.stderr
    assert len(r.lines) == 1, r.stderr
    line = r.lines[0]
    assert line.startswith('caster-bench') and 'error:' in line, line
    assert needle in line, line


@pytest.mark.parametrize('kind, args, needle', ROWS, ids=_row_ids(ROWS))
def test_bad_input_one_line_exit_2_nothing_lost(scratch, cli_env, cli_runner, kind, args,
                                                needle):
    root, places = scratch
    args = [fill(a, places) for a in args]
    needle = fill(needle, places)
    env = dict(cli_env, XDG_CACHE_HOME=str(root / 'cache'))   # a cache would show up too
    before = snapshot(root)
    r = cli_runner.run(args, root, env=env, timeout=60)
    _one_line(r, needle)
    assert snapshot(root) == before      # nothing written, changed or removed


SAMPLE = [ROWS[i] for i in (0, 14, len(ROWS) // 3, len(ROWS) // 2, -1)]


@pytest.mark.parametrize('kind, args, needle', SAMPLE, ids=_row_ids(SAMPLE))
def test_the_console_script_says_the_same(scratch, cli_env, cli_runner, kind, args, needle):
    """The installed `caster-bench` gives the fork runner's exit code and line."""
    root, places = scratch
    args = [fill(a, places) for a in args]
    env = dict(cli_env, XDG_CACHE_HOME=str(root / 'cache'))
    r = subprocess.run(['caster-bench', *args], cwd=root, env=env, capture_output=True,
                       text=True, timeout=120)
    forked = cli_runner.run(args, root, env=env)
    assert (r.returncode, r.stderr) == (forked.returncode, forked.stderr)


def test_cache_folder_below_a_file_one_line_exit_2(scratch, cli_env, cli_runner):
    """The cache folder from $XDG_CACHE_HOME is checked like a --cache-dir."""
    root, places = scratch
    env = dict(cli_env, XDG_CACHE_HOME=str(root / places['file']))
    before = snapshot(root)
    r = cli_runner.run(['chart', '--eccentric-lengths', '0.02', '--speeds', '0.5,1', '--quiet',
                        '--out', 'chart'], root, env=env)
    _one_line(r, places['file'])
    assert snapshot(root) == before
