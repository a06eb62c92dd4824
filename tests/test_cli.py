"""The command line and the README's promises about it."""

from __future__ import annotations

import json
import re
import subprocess
import sys

from ecas_mj.cli import main
from conftest import REPO


def readme_command(marker: str) -> str:
    text = (REPO / "README.md").read_text()
    match = re.search(rf"<!-- {marker} -->\n```bash\n(.+)\n```", text)
    assert match, f"README.md has no command after <!-- {marker} -->"
    return match.group(1)


def test_ci_runs_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text()
    assert "test-command" in ci  # CI reads the command from README.md rather than restating it
    command = readme_command("test-command")
    assert command.split(" && ") == ["lint-imports", "python -m pytest -q"]  # the layering contracts, then the suite


def test_install_command_pins_the_cpu_torch():
    assert "torch==2.13.0" in readme_command("install-command")


def test_predict_eval_writes_json(data_dir, tmp_path, capsys):
    out = tmp_path / "cv.json"
    assert main(["predict", "eval", "--model", "cv", "--split", "zara1", "--data-dir", str(data_dir), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["splits"]) == {"zara1"}
    assert result["splits"]["zara1"]["n"] == 2253
    assert set(result["avg"]) == {"ade", "fde"}
    assert "zara1" in capsys.readouterr().out


def test_bad_data_dir_is_one_clear_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ecas_mj.cli", "predict", "eval", "--data-dir", str(tmp_path / "none")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert "no all_data/ folder" in proc.stderr and "Traceback" not in proc.stderr
