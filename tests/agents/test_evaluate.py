import math

import numpy as np
import pytest

from agents.baselines import BangBang, RandomPolicy
from agents.evaluate import (compare, markdown_table, mean_ci, normalised_score, rollout, score_with_ci,
                             summarize, transfer_table, wilson, make_env)

from .conftest import REACH_KW


def test_mean_ci_matches_the_t_interval():
    v = [1.0, 2.0, 3.0, 4.0]
    m = mean_ci(v)
    assert m["mean"] == 2.5 and m["n"] == 4
    assert m["ci"] == pytest.approx(3.182446 * np.std(v, ddof=1) / 2, rel=1e-5)
    assert mean_ci([float("nan"), 1.0])["n"] == 1
    assert math.isnan(mean_ci([])["mean"])


def test_wilson_interval_stays_inside_0_1():
    for k, n in ((0, 10), (10, 10), (5, 10)):
        w = wilson(k, n)
        assert 0 <= w["lo"] <= w["mean"] <= w["hi"] <= 1
    assert wilson(10, 10)["lo"] == pytest.approx(0.7225, abs=1e-3)


def test_normalised_score():
    assert normalised_score(5, 1, 9) == 0.5
    assert normalised_score(9, 1, 9) == 1.0
    eps = lambda rs: [{"return": r} for r in rs]  # noqa: E731
    s = score_with_ci(eps([5, 6]), eps([1, 2]), eps([9, 10]))
    assert s["mean"] == pytest.approx(0.5)
    assert s["lo"] <= 0.5 <= s["hi"]


def test_rollout_records_an_episode(reach):
    ep = rollout(reach, BangBang(reach), 3, record=True)
    tr = ep["trajectory"]
    assert len(tr["x"]) == ep["steps"] + 1 and tr["x"][0] == ep["x0"]
    assert ep["success"] and ep["time_to_target"] == ep["steps"]
    assert ep["energy"] > 0 and ep["energy_per_distance"] > 0
    assert sum(tr["reward"]) == pytest.approx(ep["return"])


def test_compare_uses_the_same_seeds_for_every_controller():
    env = make_env("flagenv/Reach-v0", "surrogate", REACH_KW)
    ctrls = {"bang-bang": BangBang(env), "random": RandomPolicy(env), "oracle": BangBang(env)}
    r = compare("flagenv/Reach-v0", ctrls, "surrogate", 4, REACH_KW, progress=False)
    raw = r["episodes_raw"]
    for name in ctrls:
        assert [e["seed"] for e in raw[name]] == [e["seed"] for e in raw["random"]]
        assert [e["target"] for e in raw[name]] == [e["target"] for e in raw["random"]]
        assert [e["x0"] for e in raw[name]] == [e["x0"] for e in raw["random"]]
    assert r["controllers"]["bang-bang"]["score"]["mean"] == pytest.approx(1.0)  # "oracle" is bang-bang here
    assert summarize(raw["bang-bang"])["success"]["mean"] == 1.0
    md = markdown_table(r)
    assert "| bang-bang |" in md and "surrogate" in md
    assert "+0.000" in transfer_table({"surrogate": r}, "bang-bang")
    short = dict(r, episodes=2)
    assert "| rft | 2 |" in transfer_table({"surrogate": r, "rft": short}, "bang-bang")


def test_vs_oracle_counts_the_episodes_above_the_oracle():
    from agents.evaluate import oracle_slack, vs_oracle

    orc = [{"seed": s, "return": 1.0} for s in range(4)]
    eps = [{"seed": 0, "return": 1.0}, {"seed": 1, "return": 1.25}, {"seed": 2, "return": 0.5},
           {"seed": 3, "return": 1.0 + 1e-12}]
    v = vs_oracle(eps, orc)
    assert v["n_beats"] == 1 and v["n"] == 4 and v["beats_oracle"] == 0.25  # a tie up to round-off is no win
    assert v["max_excess"] == pytest.approx(0.25)
    below = vs_oracle([{"seed": 0, "return": 0.75}], orc)
    assert below["n_beats"] == 0 and below["max_excess"] == pytest.approx(-0.25)
    sl = oracle_slack({"episodes_raw": {"oracle": orc, "a": eps, "b": [{"seed": 2, "return": 1.5}]}})
    assert sl["n_beats"] == 2 and sl["n"] == 5 and sl["beats_oracle"] == 0.4
    assert sl["max_excess"] == pytest.approx(0.5) and sl["max_excess_controller"] == "b"
    assert sl["max_excess_seed"] == 2 and sl["beaten_by"] == ["a", "b"]


def test_compare_reports_the_oracle_slack():
    env = make_env("flagenv/Reach-v0", "surrogate", REACH_KW)
    # a stand-in "oracle" that a real controller beats
    ctrls = {"bang-bang": BangBang(env), "oracle": RandomPolicy(env)}
    r = compare("flagenv/Reach-v0", ctrls, "surrogate", 3, REACH_KW, progress=False)
    v = r["controllers"]["bang-bang"]["vs_oracle"]
    assert v["n"] == 3 and v["n_beats"] == 3 and v["max_excess"] > 0
    assert "vs_oracle" not in r["controllers"]["oracle"]
    assert r["oracle_slack"]["n_beats"] == 3
    md = markdown_table(r)
    assert "| 3/3 (max +" in md and "Oracle slack: 3 of 3" in md
