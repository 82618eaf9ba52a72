"""tools/probe_attempt.py: a bad time range and a misspelt scenario key are clear errors."""
import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "tools" / "probe_attempt.py"
_spec = importlib.util.spec_from_file_location("probe_attempt", _PATH)
probe_attempt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(probe_attempt)


def test_a_start_after_the_end_is_refused(capsys):
    with pytest.raises(SystemExit) as e:
        probe_attempt.main(["--seed", "0", "--object", "obj00_box", "--start", "5", "--end", "1"])
    assert e.value.code == 2 and "--start < --end" in capsys.readouterr().err


def test_a_misspelt_scenario_key_is_named(capsys):
    code = probe_attempt.main(["--seed", "0", "--object", "obj00_box", "--start", "0", "--end", "1",
                               "--scenario-text", "{planer: {}}"])
    assert code == 2 and "planer" in capsys.readouterr().err
