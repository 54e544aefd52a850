"""The shipped real files are the bytes their README names (origin and licence there)."""
from __future__ import annotations

import hashlib
import re

from conftest import REAL


def test_every_shipped_real_file_matches_its_readme_sha256():
    text = (REAL / "README.md").read_text()
    sums = dict((name, h) for h, name in re.findall(r"^([0-9a-f]{64})  (\S+)$", text, flags=re.M))
    files = sorted(p.name for p in REAL.iterdir() if p.name != "README.md")
    assert files and sorted(sums) == files  # every file listed, nothing listed that is absent
    for name, want in sums.items():
        assert hashlib.sha256((REAL / name).read_bytes()).hexdigest() == want, name
