"""Every file a docstring, comment or document of the repository names exists in it."""
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROOTS = ("stack", "systems", "models", "tests", "benchmarks", "docs", "scenarios", "data_manifests")
# a repository path: one of the roots, then path segments, ending in a file name with a suffix
_ROOTS_RE = "|".join(ROOTS)
PATH = re.compile(rf"(?<![\w./-])((?:{_ROOTS_RE})/[\w./-]*\w\."
                  r"(?:py|md|yaml|yml|json|sdf|urdf|xml|png|npz|txt|obj))")
SOURCES = sorted(p for pattern in ("*.md", "*.py", "*.yaml", ".ci/run") for p in REPO.glob(pattern)) + sorted(
    p for root in ROOTS[:-1] for suffix in ("*.py", "*.md", "*.yaml") for p in (REPO / root).rglob(suffix)
    if "__pycache__" not in p.parts and not p.name.endswith(".pt.md"))


def named_paths(path: Path) -> list[str]:
    return sorted(set(PATH.findall(path.read_text(errors="replace"))))


def test_paths_are_found():
    assert "docs/DESIGN.md" in named_paths(REPO / "README.md")


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: str(p.relative_to(REPO)))
def test_named_files_exist(source):
    missing = [p for p in named_paths(source) if not (REPO / p).exists() and "*" not in p]
    assert not missing, f"{source.relative_to(REPO)} names files the repository lacks: {missing}"
