"""The machine a benchmark figure was measured on (printed with every benchmark)."""

from __future__ import annotations

import os
import platform


def _cpu_model() -> str:
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def machine() -> dict:
    """CPU model, cores, Python, system and the 1-minute load average of this machine."""
    return {'cpu': _cpu_model(), 'cores': os.cpu_count(), 'python': platform.python_version(),
            'system': f'{platform.system()} {platform.release()}',
            'load_average_1min': round(os.getloadavg()[0], 2)}
