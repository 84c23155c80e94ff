"""The README's first two commands are the contract with a fresh machine and with CI."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _first_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.+?)\n```", text)[:2]


def test_readme_opens_with_install_run_and_test_commands():
    run_cmd, test_cmd = _first_commands()
    assert "pip install torch==2.13.0" in run_cmd and "harness " in run_cmd
    assert "pytest" in test_cmd


def test_ci_runs_the_readme_test_command_verbatim():
    _, test_cmd = _first_commands()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci
