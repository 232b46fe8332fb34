import gymnasium as gym
import numpy as np
import pytest


@pytest.mark.parametrize("env_id", ["flagenv/Reach-v0", "flagenv/Shuttle-v0"])
def test_rgb_array_frames(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.metadata["render_fps"] > 0
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(3):
        env.step(env.action_space.n - 1)
    f1 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    assert f0.shape == f1.shape
    assert not np.array_equal(f0, f1)  # the swimmer moved and its hairs grew
    env.close()


def test_render_without_mode_warns():
    env = gym.make("flagenv/Reach-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_record_video_wrapper(tmp_path):
    import moviepy  # noqa: F401  (RecordVideo's encoder; in the test extra)
    env = gym.wrappers.RecordVideo(gym.make("flagenv/Reach-v0", render_mode="rgb_array"), str(tmp_path))
    env.reset(seed=0)
    for _ in range(5):
        env.step(4)
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def test_cli_render_writes_gif(tmp_path):
    from flagenv.cli import main

    out = tmp_path / "roll.gif"
    assert main(["render", "--id", "flagenv/Shuttle-v0", "--steps", "4", "--seed", "1", "--policy", "bang-bang",
                 "--out", str(out)]) == 0
    import imageio.v3 as iio

    frames = iio.imread(out)
    assert frames.shape[0] == 5 and frames.dtype == np.uint8


def test_cli_render_bad_id(capsys):
    from flagenv.cli import main

    assert main(["render", "--id", "flagenv/Nope-v0", "--steps", "2", "--out", "x.gif"]) == 2
    assert "flagenv: error" in capsys.readouterr().err


def test_human_mode_runs_headless(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    env = gym.make("flagenv/Reach-v0", render_mode="human")
    env.reset(seed=0)
    for _ in range(2):
        env.step(4)
    assert env.render() is None
    env.close()


def test_render_flow_needs_bem():
    with pytest.raises(ValueError, match="bem"):
        gym.make("flagenv/Reach-v0", render_mode="rgb_array", render_flow=True)


@pytest.mark.slow
def test_render_flow_field_at_bem():
    env = gym.make("flagenv/Reach-v0", fidelity="bem", render_mode="rgb_array", render_flow=True)
    env.reset(seed=2)
    env.step(4)
    plain = gym.make("flagenv/Reach-v0", fidelity="bem", render_mode="rgb_array")
    plain.reset(seed=2)
    plain.step(4)
    f, g = env.render(), plain.render()
    assert f.shape == g.shape and f.dtype == np.uint8
    assert not np.array_equal(f, g)  # the arrows of the flow are drawn
