"""The README and docs/ link only to files that are in the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def _documents():
    return [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))


def test_relative_links_resolve_to_repository_files():
    broken = []
    for doc in _documents():
        for target in LINK.findall(doc.read_text()):
            if re.match(r'[a-z]+://|mailto:|#', target):
                continue
            path = (doc.parent / target.split('#', 1)[0]).resolve()
            if not path.exists() or ROOT not in path.parents:
                broken.append(f'{doc.relative_to(ROOT)}: {target}')
    assert not broken, broken


def test_no_issue_numbers_in_documents_or_sources():
    pattern = re.compile(r'\bissues? #?\d+\b', re.I)
    files = _documents() + sorted((ROOT / 'src').rglob('*.py')) + sorted(
        (ROOT / 'tests').rglob('*.py'))
    hits = [f'{f.relative_to(ROOT)}: {m.group(0)}' for f in files
            for m in pattern.finditer(f.read_text())]
    assert not hits, hits
