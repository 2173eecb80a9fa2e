"""What the bench consists of: one definition for `caster-bench run` and bench.launch.py.

Each entry of :data:`BENCH_NODES` is one node process: the package and executable that
``ros2 run`` would start, the node name, whether it runs on simulated time, and which
parameter files it reads. :func:`bench_nodes` turns them into concrete
:class:`NodeProcess` entries for one scenario (case, real-time factor), from which
:mod:`caster_bench.bench.processes` builds the command lines and
``launch/bench.launch.py`` builds its ``Node`` actions. So the two cannot disagree.

Adding a process to the bench (e.g. the recorder) is one more :class:`BenchNode` in
:data:`BENCH_NODES`; ``optional=True`` lets ``bench_nodes(without=...)`` leave it out.
The swivel damper (:data:`DAMPER`) joins only when asked for: ``bench_nodes(damper=...)``
with its parameters, and ``loop=...`` gives the simulator's side of the loop (its
``loop_delay_s`` and actuator).
The node names come from the contract (caster_sim.ros.contract, a light import: QoS and
message types only), so the launch file and the CLI still import this module cheaply.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from typing import Any, Iterable, Mapping

from caster_sim.ros.contract import (DETECTOR_NODE, PENDULUM_NODE, RECORDER_NODE, SIM_NODE,
                                     TREADMILL_NODE)

DAMPER_NODE = 'swivel_damper'
DAMPER_PARAMETERS = ('gain', 'yaw_gain', 'torque_limit_nm')     # swivel_damper_node's
LOOP_PARAMETERS = ('loop_delay_s', 'torque_limit_nm', 'bandwidth_hz', 'delay_s')  # sim_node's

# Parameter files, installed in share/caster_sim/config (from the repository's config/).
CONFIG_PACKAGE = 'caster_sim'
DEFAULTS_FILE = 'defaults.yaml'


def case_file(case: int) -> str:
    """File name of the Table II case preset ``case`` (1 to 7) in the config directory."""
    return f'case{int(case)}.yaml'


@dataclass(frozen=True)
class BenchNode:
    """One process of the bench, independent of the scenario.

    package, executable: as in ``ros2 run PACKAGE EXECUTABLE``.
    name: the node name (``-r __node:=name``, launch's ``Node(name=...)``).
    use_sim_time: the node measures time on ``/clock`` (every node but the simulator).
    params_files: read the bench's parameter files (defaults and the case preset).
    scenario_parameters: names of the scenario values (see :func:`bench_nodes`) this node
        receives as ``-p name:=value``.
    optional: may be left out with ``bench_nodes(without=[name])``.
    imu_subscriber: subscribes /caster/imu; the simulator holds its start until every
        such node of the bench has subscribed (``wait_for_subscribers``), so none of them
        misses a sample.
    """

    package: str
    executable: str
    name: str
    use_sim_time: bool = True
    params_files: bool = True
    scenario_parameters: tuple[str, ...] = ()
    optional: bool = False
    imu_subscriber: bool = False


# What a bench records unless told otherwise: bags go to bags/ below the working directory.
DEFAULT_BAG_DIR = 'bags'
RECORDER = RECORDER_NODE


# The bench, in start order. The simulator publishes /clock; the other nodes follow it.
BENCH_NODES: list[BenchNode] = [
    # First, so it subscribes before anything is published (the simulator waits for it).
    BenchNode('caster_bench', 'recorder_node', RECORDER, use_sim_time=False,
              params_files=False, scenario_parameters=('output_dir', 'bag_name'),
              optional=True, imu_subscriber=True),
    BenchNode('caster_sim', 'sim_node', SIM_NODE, use_sim_time=False,
              scenario_parameters=('case', 'real_time_factor', 'wait_for_subscribers')),
    BenchNode('caster_bench', 'treadmill_node', TREADMILL_NODE),
    BenchNode('caster_bench', 'pendulum_node', PENDULUM_NODE),
    BenchNode('caster_bench', 'detector_node', DETECTOR_NODE, imu_subscriber=True),
]

# The controller of the swivel loop: with the bench's parameter files (a user's file may set
# its gain), on no clock (it answers each Imu sample at the sample's stamp).
DAMPER = BenchNode('caster_bench', 'swivel_damper_node', DAMPER_NODE, use_sim_time=False,
                   imu_subscriber=True)


@dataclass(frozen=True)
class NodeProcess:
    """A bench node for one scenario: everything needed to start it."""

    package: str
    executable: str
    name: str
    params_files: tuple[str, ...]           # absolute paths, in order (later ones win)
    parameters: Mapping[str, Any] = field(default_factory=dict)   # -p overrides, last

    def ros_arguments(self) -> list[str]:
        """Return the ``--ros-args ...`` part of the command line, as ``ros2 run`` gets it."""
        args = ['--ros-args', '-r', f'__node:={self.name}']
        for path in self.params_files:
            args += ['--params-file', path]
        for key, value in self.parameters.items():
            args += ['-p', f'{key}:={format_value(value)}']
        return args


def format_value(value: Any) -> str:
    """Format a parameter value as rcl parses it on the command line (YAML scalars)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)   # '3.0', never '3' (an integer would not fit a double parameter)
    if isinstance(value, str) and _needs_quotes(value):
        # rcl reads `-p name:=` (empty) as no value at all and '1.0' or 'true' as numbers
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def _needs_quotes(text: str) -> bool:
    import yaml
    try:
        return text == '' or yaml.safe_load(text) != text
    except yaml.YAMLError:
        return True


def check_scenario(case: int, real_time_factor: float) -> None:
    """Reject a case outside Table II or a non-positive real-time factor (ValueError)."""
    if isinstance(case, bool) or not isinstance(case, int) or not 1 <= case <= 7:
        raise ValueError(f'case={case!r} is not a Table II case; allowed cases 1 to 7')
    if not (isinstance(real_time_factor, (int, float)) and math.isfinite(real_time_factor)
            and 0.0 < real_time_factor <= 100.0):
        raise ValueError(f'real_time_factor={real_time_factor!r} is outside the allowed '
                         'range (0, 100]')


def bench_nodes(case: int = 1, real_time_factor: float = 1.0, *, config_dir: str,
                without: Iterable[str] = (), nodes: Iterable[BenchNode] | None = None,
                output_dir: str = DEFAULT_BAG_DIR, bag_name: str = '',
                damper: Mapping[str, Any] | None = None,
                loop: Mapping[str, Any] | None = None) -> list[NodeProcess]:
    """Return the bench's processes for one scenario, in start order.

    Args:
        case: Table II case (1 to 7): the simulator gets ``case`` and the case file.
        real_time_factor: pace of the simulation (1.0 = real time).
        config_dir: directory of the parameter files (share/caster_sim/config).
        without: names of optional nodes to leave out.
        nodes: the bench definition (default :data:`BENCH_NODES`).
        output_dir, bag_name: where the recorder writes its bag (empty name: timestamped).
        damper: add :data:`DAMPER`, last, with these parameters (of DAMPER_PARAMETERS).
        loop: the simulator's loop parameters (of LOOP_PARAMETERS), e.g. ``loop_delay_s``.
    """
    check_scenario(case, float(real_time_factor))
    _check_names('damper', damper, DAMPER_PARAMETERS)
    _check_names('loop', loop, LOOP_PARAMETERS)
    without = set(without)
    nodes = list(BENCH_NODES if nodes is None else nodes) + ([DAMPER] if damper else [])
    unknown = without - {n.name for n in nodes if n.optional}
    if unknown:
        raise ValueError(f'cannot leave out {", ".join(sorted(unknown))}: optional nodes are '
                         f'{", ".join(n.name for n in nodes if n.optional) or "none"}')
    scenario = {'case': int(case), 'real_time_factor': float(real_time_factor),
                'output_dir': str(output_dir), 'bag_name': str(bag_name),
                'wait_for_subscribers': sum(1 for n in nodes
                                            if n.imu_subscriber and n.name not in without)}
    files = tuple(os.path.join(config_dir, f) for f in (DEFAULTS_FILE, case_file(case)))
    out = []
    for node in nodes:
        if node.name in without:
            continue
        parameters: dict[str, Any] = {k: scenario[k] for k in node.scenario_parameters}
        parameters['use_sim_time'] = node.use_sim_time
        if node.name == SIM_NODE:
            parameters.update(loop or {})
        if node is DAMPER:
            parameters.update(damper)
        out.append(NodeProcess(node.package, node.executable, node.name,
                               files if node.params_files else (), parameters))
    return out


def _check_names(what: str, values: Mapping[str, Any] | None, allowed: tuple[str, ...]) -> None:
    unknown = set(values or {}) - set(allowed)
    if unknown:
        raise ValueError(f'{what} parameters {", ".join(sorted(unknown))} are not among '
                         f'{", ".join(allowed)}')
