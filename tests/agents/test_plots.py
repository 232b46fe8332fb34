import pytest

from agents import plots
from agents.baselines import BangBang, RandomPolicy
from agents.evaluate import compare, make_env

from .conftest import REACH_KW


@pytest.fixture(scope="module")
def result():
    env = make_env("flagenv/Reach-v0", "surrogate", REACH_KW)
    ctrls = {"bang-bang": BangBang(env), "random": RandomPolicy(env)}
    return compare("flagenv/Reach-v0", ctrls, "surrogate", 2, REACH_KW, record=2, progress=False)


def test_trajectories_and_bars_are_written(tmp_path, result):
    p = plots.trajectories(result["episodes_raw"], tmp_path / "t.png")
    assert p.stat().st_size > 5000
    p = plots.return_bars({"surrogate": result, "again": result}, tmp_path / "b.png")
    assert p.stat().st_size > 5000


def test_each_target_band_has_its_trajectory_colour(tmp_path, result, monkeypatch):
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "close", lambda *a, **k: None)  # keep the figure to inspect it
    plots.trajectories(result["episodes_raw"], tmp_path / "t.png")
    fig = plt.gcf()
    panels = [ax for ax in fig.axes if ax.get_ylabel() == "x [λ]"]
    assert len(panels) == 2
    for ax in panels:
        bands = [mcolors.to_hex(p.get_facecolor()) for p in ax.patches]
        outlines = [mcolors.to_hex(ln.get_color()) for ln in ax.lines if len(ln.get_xdata()) > 1]
        ends = [mcolors.to_hex(ln.get_markerfacecolor()) for ln in ax.lines if len(ln.get_xdata()) == 1]
        assert len(bands) == 2 and bands == outlines == ends  # band j, line j and end marker j share a colour
        assert len(set(bands)) == len(bands)  # and the episodes of a panel differ
    plt.close(fig)


def test_learning_curve_from_monitor_files(tmp_path):
    mon = tmp_path / "monitor"
    mon.mkdir()
    (mon / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1.0,10,0.1\n2.0,20,0.2\n3.0,5,0.3\n')
    steps, R = plots.read_monitor(tmp_path)
    assert list(steps) == [10, 30, 35] and list(R) == [1.0, 2.0, 3.0]
    p = plots.learning_curve(tmp_path, tmp_path / "lc.png", reference={"oracle": 3.0})
    assert p.stat().st_size > 5000


def test_rollout_gif(tmp_path):
    env = make_env("flagenv/Reach-v0", "surrogate", REACH_KW)
    p = plots.rollout_gif("flagenv/Reach-v0", BangBang(env), tmp_path / "r.gif", seed=1, env_kwargs=REACH_KW,
                          max_frames=4)
    assert p is not None and p.stat().st_size > 1000
