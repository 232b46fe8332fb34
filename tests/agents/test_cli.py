import subprocess
import sys

import pytest

from flagenv.cli import main


def test_flagenv_cli_does_not_import_torch():
    code = ("import sys; from flagenv.cli import build_parser; build_parser(); import flagenv.physics; "
            "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_train_and_evaluate_are_registered(capsys):
    for cmd in ("train", "evaluate"):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0
    assert "--model" in capsys.readouterr().out


@pytest.mark.slow
def test_train_then_evaluate_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", "flagenv/Reach-v0", "--timesteps", "2048", "--out", str(out), "--quiet"]) == 0
    assert main(["evaluate", "--model", str(out), "--episodes", "3", "--fidelity", "surrogate,rft", "--plots",
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "| oracle |" in text and "Transfer" in text
    assert (out / "evaluation.json").exists() and (out / "returns.png").exists()
