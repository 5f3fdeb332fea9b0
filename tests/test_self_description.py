"""The package speaks of itself: code, docstrings, tests, docs, examples and the README carry no
calendar dates, no work-history words ("stop 31", "issue 12", "the issue's floor") and no paths
outside the repository. Measurements and their dates live in benchmarks/RESULTS.md alone."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_SCANNED = ("trackride_jax", "tests", "studies", "docs", "examples", "benchmarks", ".ci")
_SUFFIXES = {".py", ".md", ".rst", ".toml", ".txt", ".cfg", ""}
_EXEMPT = {ROOT / "benchmarks" / "RESULTS.md",  # the measurement log: dated by design
           Path(__file__).resolve()}  # this file names what it looks for

_PATTERNS = {
    "a calendar date": re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b"),
    "a work-history word": re.compile(r"\b(?:stops? \d+\b(?![.\d])|issues? #?\d+|issue's floor|this stop\b)", re.IGNORECASE),
    "a path outside the repository": re.compile(r"\.\./shared\b|/work/\w"),
}


def _files():
    yield ROOT / "README.md"
    yield ROOT / "pyproject.toml"
    for top in _SCANNED:
        for path in sorted((ROOT / top).rglob("*")):
            if path.is_file() and path.suffix in _SUFFIXES and path not in _EXEMPT and "_build" not in path.parts \
                    and "__pycache__" not in path.parts:
                yield path


def test_no_dates_history_words_or_outside_paths():
    found = []
    for path in _files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), 1):
            for what, pattern in _PATTERNS.items():
                if pattern.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{lineno}: {what}: {line.strip()[:100]}")
    assert not found, "\n".join(found)


def test_the_check_finds_what_it_looks_for():
    # the patterns themselves, on lines that must be caught and lines that must not
    caught = ["Measured 2026-12-20 on two cores", "until stop 31 one test", "(issue 12)", "the issue's floor is 1 %",
              "as summarised in ../shared/notes/terrain.md"]
    kept = ["ISO 8608 class D", "wheel 3 of 7", "a bump stop 0.1 m above", "ISO 2631-1", "stop at the bound"]
    for line in caught:
        assert any(p.search(line) for p in _PATTERNS.values()), line
    for line in kept:
        assert not any(p.search(line) for p in _PATTERNS.values()), line
