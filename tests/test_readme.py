"""The README's "Use it from Python" block runs as written.

Every ```python block of README.md is executed, in order, in one namespace,
in a scratch folder that holds a tiny trained run at ``runs/main`` (the path
the block loads; ``python scripts/main_job.py`` writes the real one).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_a_python_block_with_the_three_uses():
    blocks = python_blocks(README.read_text())
    assert blocks, "README.md has no ```python block"
    code = "\n".join(blocks)
    for needle in ("gym.make(", "VecNormalize.load(", "PPO.load(", "SwimmerParams(", "make_solver(", "Nm="):
        assert needle in code, needle


@pytest.fixture
def tiny_run(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    from agents.train import train

    train("flagenv/Reach-v0", timesteps=512, out=tmp_path / "runs" / "main", n_envs=2, eval_freq=10**9,
          save_freq=10**9, progress=False, overrides={"n_steps": 128, "batch_size": 64, "n_epochs": 1})
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_readme_python_block_runs(tiny_run, capsys):
    namespace: dict = {"__name__": "__readme__"}
    for block in python_blocks(README.read_text()):
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 - our own README
    out = capsys.readouterr().out
    assert "success" in out and "U =" in out
