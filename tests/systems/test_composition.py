"""The README's composition example: the loop's systems wired in a user's own DiagramBuilder,
without the referee, simulated for one attempt (the block is run as the README shows it)."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MARK = "<!-- composition example -->"


def readme_example() -> str:
    text = (REPO / "README.md").read_text()
    assert MARK in text, f"README.md lost its {MARK!r} block"
    block = text.split(MARK, 1)[1].split("```python", 1)[1].split("```", 1)[0]
    return block


def test_the_readme_composition_example_runs_one_attempt(capsys):
    namespace: dict = {}
    exec(compile(readme_example(), "README.md (composition example)", "exec"), namespace)
    attempt = namespace["attempt"]
    assert attempt["t_end"] > attempt["t_start"] > 0.0
    # without a referee the planner judged by the gripper's opening: consistent with what it sensed
    held = attempt["width_after_close"] >= namespace["scenario"].planner.holding_width
    assert attempt["success"] == held or attempt["failure_reason"] in ("slipped", "motion_error"), attempt
    assert "object" not in attempt, "no referee: nothing judged from the true poses"
    assert capsys.readouterr().out.strip(), "the example prints the attempt"
