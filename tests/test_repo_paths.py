"""The repository carries its data: no test, script or benchmark reads a path outside it.

A clone on its own (no shared data folder beside it, no particular checkout path) must run every
test. This scans the sources for the two ways a path leaves the repository: a parent of the
project root (``ROOT.parent``, ``parents[2]``, ``".."``) and an absolute path to a checkout or
shared folder (``/work/...``, ``/home/...``, the shared real-file folder).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted([*ROOT.glob("tests/*.py"), *ROOT.glob("scripts/**/*.py"), *ROOT.glob("scripts/freecad/*.FCMacro")])
OUTSIDE = [
    (re.compile(r"shared[/\\\"' ,]+fixtures-real|\.\./shared"), "the shared folder beside the checkout"),
    (re.compile(r"[\"']/(work|home|root|Users|tmp/bash_jobs)/"), "an absolute path of one machine"),
    (re.compile(r"ROOT\.parent\b(?!\s*\))"), "the project root's parent"),
    (re.compile(r"\.parents\[2\]"), "the project root's parent"),
    (re.compile(r"ROOT\s*/\s*[\"']\.\.[\"']"), "the project root's parent"),
]


def offending(text: str) -> list:
    """``(line number, what)`` of each line of ``text`` naming a path outside the repository."""
    out = []
    for no, line in enumerate(text.splitlines(), 1):
        for pat, what in OUTSIDE:
            if pat.search(line):
                out.append((no, what))
    return out


def test_the_scan_finds_what_it_must():
    bad = ['REAL = ROOT / ".." / "shared" / "fixtures-real"', 'WAVE = "/work/main/fixtures/wave_roof.step"',
           'X = ROOT.parent / "data"', 'Y = Path(__file__).resolve().parents[2] / "x"']
    assert [len(offending(b)) > 0 for b in bad] == [True] * 4
    assert offending('REAL = ROOT / "fixtures" / "real"') == []


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_path_outside_the_repository(path):
    if path.resolve() == Path(__file__).resolve():
        return  # this file names the patterns it looks for
    hits = offending(path.read_text(encoding="utf-8", errors="replace"))
    assert not hits, f"{path.relative_to(ROOT)}: " + "; ".join(f"line {n}: {w}" for n, w in hits)
