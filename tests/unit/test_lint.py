"""The code is lint-clean by the configuration in pyproject.toml (ruff)."""
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_ruff_finds_nothing():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "."], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"ruff check (pyproject.toml's [tool.ruff]):\n{proc.stdout}{proc.stderr}"
