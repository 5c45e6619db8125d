"""The documents stand alone: a short README with set-up first, nothing that points outside
the repository, no diary."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP = {".git", ".venv", "data/results", "data/cache", "build"}
TEXT = {".md", ".py", ".toml", ".txt", ".csv", ".cfg", ".yml", ".yaml", ""}


def _text_files():
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT).as_posix()
        if any(rel == s or rel.startswith(s + "/") for s in SKIP) or "__pycache__" in rel or ".egg-info" in rel:
            continue
        if path.is_file() and path.suffix in TEXT and path.stat().st_size < 2_000_000:
            yield rel, path.read_text(errors="replace")


def test_the_readme_is_short_and_starts_with_set_up():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300
    first_screen = "\n".join(lines[:40])
    for needed in ("make study", "make test", ".venv/bin/shimmy", "data/results/"):
        assert needed in first_screen, needed
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_no_document_points_outside_the_repository():
    outside = re.compile(r"\.\./shared|shared/(PHYSICS|ARCHITECTURE|seed)|PHYSICS\.md|seed/wheel")
    found = [rel for rel, text in _text_files() if outside.search(text) and rel != "tests/test_docs.py"]
    assert found == []


def test_no_text_speaks_of_sessions():
    word = re.compile(r"\bsessions?\b", re.IGNORECASE)
    found = []
    for rel, text in _text_files():
        for line in text.splitlines():
            if word.search(line.replace('scope="session"', "")) and rel != "tests/test_docs.py":
                found.append(f"{rel}: {line.strip()}")
    assert found == []


def test_every_linked_document_exists():
    for rel in ("README.md", "CONTRIBUTING.md", "docs/theory.md", "docs/provenance.md"):
        text = (ROOT / rel).read_text()
        for target in re.findall(r"\]\(([^)#]+)\)", text):
            if "://" not in target:
                assert (ROOT / rel).parent.joinpath(target).exists(), f"{rel} links to {target}"
