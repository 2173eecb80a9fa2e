"""The detector's journal: which applied hits it answered, which it was still watching.

Every applied hit gets exactly one verdict, also across restarts of the detector. A
restarted detector receives the simulator's acknowledgements again (transient local:
the last 100), and must tell those its predecessor answered (SIGINT: it said "not
judged: stopped") from those nobody answered (it was SIGKILLed mid-watch, or no detector
ran). The verdicts of a process that is gone are gone with it on DDS, so the detector
writes what it answered and what it watches to a small file, replaced atomically
(write to a temporary name, rename) at each change: a few times per hit, never per
sample.

A hit is named by its id and the publication time of its acknowledgement (``key``): a
hit id alone may repeat (hand-made hits, another session in the same domain), the pair
never does. Entries older than :data:`KEEP_S` are dropped.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import time

from caster_sim.ros.runs import SAME_HIT_S

KEEP_S = 3600.0          # wall seconds an entry is kept
MAX_ANSWERED = 1000      # answered hits kept (the simulator keeps 100 acknowledgements)


def key(hit_id: float, sent_ns: int) -> str:
    """Return the journal's name of a hit: its id and when its ack was published."""
    return f'{hit_id:.0f}@{int(sent_ns)}'


def default_path(node_name: str, domain_id: str | None = None) -> str:
    """Return where a detector of ``node_name`` keeps its journal (per ROS_DOMAIN_ID).

    ``$XDG_STATE_HOME/caster_bench`` (default ``~/.local/state/caster_bench``).
    """
    base = os.environ.get('XDG_STATE_HOME') or os.path.join(
        os.path.expanduser('~'), '.local', 'state')
    domain = domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', '0')
    name = re.sub(r'[^A-Za-z0-9_.-]+', '_', node_name.strip('/')) or 'detector'
    return os.path.join(base, 'caster_bench', f'{name}-domain{domain or 0}.json')


class Journal:
    """The answered and the watched hits, in a file (``path`` None: in memory only).

    ``error`` says why the file cannot be used (the journal then lives in memory: a
    restarted detector would answer again what this one answered).
    """

    def __init__(self, path: str | None, clock=time.time):
        self.path = path
        self._clock = clock
        self.error: str | None = None
        self.answered: dict[str, float] = {}     # key -> wall time answered
        self.watched: dict[str, dict] = {}       # key -> what a successor needs
        if path is not None:
            self._load()

    def _load(self) -> None:
        try:
            with open(self.path, encoding='utf-8') as f:
                data = json.load(f)
            now = self._clock()
            self.answered = {k: float(v) for k, v in data.get('answered', {}).items()
                             if now - float(v) <= KEEP_S}
            self.watched = {k: dict(v) for k, v in data.get('watched', {}).items()
                            if now - float(v.get('wall', 0.0)) <= KEEP_S}
        except FileNotFoundError:
            pass
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            self.error = f'journal {self.path} unreadable ({exc}): starting a new one'

    def was_answered(self, k: str) -> bool:
        """Say whether a detector answered the hit ``k``.

        Also when it answered the same hit acknowledged by another simulator: the same id,
        sent within SAME_HIT_S (caster_sim.ros.runs).
        """
        if k in self.answered:
            return True
        hit, sent = k.split('@')
        return any(a.split('@')[0] == hit and abs(int(a.split('@')[1]) - int(sent))
                   < SAME_HIT_S * 1e9 for a in self.answered)

    def inherited(self, k: str) -> dict | None:
        """Return what a detector that stopped without answering hit ``k`` left (or None)."""
        return self.watched.get(k)

    def watch(self, k: str, entry: dict) -> None:
        """Note that hit ``k`` is watched (``entry``: what a successor needs)."""
        self.watched[k] = dict(entry, wall=self._clock())
        self._save()

    def answer(self, k: str) -> None:
        """Note that hit ``k`` got its verdict."""
        self.watched.pop(k, None)
        self.answered[k] = self._clock()
        if len(self.answered) > MAX_ANSWERED:
            for old in sorted(self.answered, key=self.answered.get)[:-MAX_ANSWERED]:
                del self.answered[old]
        self._save()

    def _save(self) -> None:
        if self.path is None or self.error is not None and 'unwritable' in self.error:
            return
        tmp = None
        try:
            os.makedirs(os.path.dirname(self.path), exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix='.journal-', dir=os.path.dirname(self.path))
            with os.fdopen(fd, 'w', encoding='utf-8') as f:
                json.dump({'answered': self.answered, 'watched': self.watched}, f)
            os.replace(tmp, self.path)
        except OSError as exc:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
            self.error = (f'journal {self.path} unwritable ({exc}): a restarted detector '
                          'cannot tell which hits this one answered')
