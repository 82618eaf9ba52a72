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


DOTTED = re.compile(r"(?<![\w.])((?:stack|systems)\.[A-Za-z_][\w]*(?:\.[A-Za-z_]\w*)*)")


def _resolves(dotted: str) -> bool:
    """A dotted name is a module of the repository, or an attribute (chain) of one."""
    import importlib

    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        name = ".".join(parts[:k])
        path = REPO.joinpath(*parts[:k])
        if path.with_suffix(".py").is_file() or (path / "__init__.py").is_file():
            obj = importlib.import_module(name)
            for attr in parts[k:]:
                if not hasattr(obj, attr):
                    return False
                obj = getattr(obj, attr)
            return True
    return False


# (the scripts that made stored test data ran at older commits, under older module names)
@pytest.mark.parametrize("source", [p for p in SOURCES if p.suffix in (".py", ".md")
                                    and "data" not in p.relative_to(REPO).parts[:3]],
                         ids=lambda p: str(p.relative_to(REPO)))
def test_named_modules_and_functions_exist(source):
    """``stack.x.y``, ``systems.z.W`` in docstrings, comments and documents name real things."""
    text = source.read_text(errors="replace")
    examples = {"stack.x.y", "stack.x.y.Class", "systems.z.W"}  # this test's own examples
    names = sorted({n.rstrip(".") for n in DOTTED.findall(text)} - examples)
    missing = [n for n in names if not _resolves(n)]
    assert not missing, f"{source.relative_to(REPO)} names what the code lacks: {missing}"
