import json

import pytest

from flagenv.fidelity.auto import choose_fidelity
from flagenv.fidelity.bench import SCENES, execute, make_cases, markdown, pareto_plot, run_case, summarise
from flagenv.physics import SwimmerParams


def test_suite_covers_every_rung_and_has_one_reference_per_scene():
    cases = make_cases()
    assert len([s for s in SCENES if not s.channel]) == 12 and len([s for s in SCENES if s.channel]) >= 4
    refs = [c for c in cases if c["label"] == "reference"]
    assert len(refs) == len(SCENES)
    rungs = {c["rung"] for c in cases}
    assert rungs == {"fsi", "bem", "rft", "envelope", "surrogate"}
    # the surrogate only where its table holds (A*=0.05, L*=1, Nm=16, rigid)
    for c in cases:
        if c["rung"] == "surrogate":
            assert (c["A"], c["L"], c["Fm"]) == (0.05, 1.0, 0.0) and c["Nm"] in (0, 16)
            assert c.get("W") is None  # the surrogate has no walls


def test_channel_scenes_run_bem_with_walls_and_wall_less_rungs_in_free_space():
    from flagenv.fidelity.bench import FREE_LABEL, _params

    chan = [c for c in make_cases() if c.get("W") is not None]
    assert {c["scene"] for c in chan} == {s.name for s in SCENES if s.channel}
    for c in chan:
        walls = c.get("walls", True)
        p = _params(c, c["res"], walls=walls)
        assert p.mode == "free"
        if walls:
            assert c["rung"] == "bem" and p.domain == "channel" and (p.W, p.y0, p.theta) == (c["W"], c["y0"], c["theta"])
        else:  # the same swimmer without the walls
            assert c["label"] == FREE_LABEL and p.domain == "finite" and c["rung"] in ("bem", "rft")
    # a near-wall scene is in the suite
    assert any(s.channel and s.W / 2 - abs(s.y0) < 0.5 for s in SCENES)


def _channel_cases(y0=0.6):
    scene = {"scene": "near wall", "A": 0.05, "L": 1.0, "H": 0.125, "Nm": 16, "Fm": 0.0, "mode": "free", "W": 2.0,
             "y0": y0, "theta": 0.0}
    return [{**scene, "rung": "bem", "label": "reference", "res": {"n": 32, "hair_x": 1}},
            {**scene, "rung": "bem", "label": "free space", "res": {"n": 32, "hair_x": 1}, "walls": False},
            {**scene, "rung": "rft", "label": "free space", "res": {"n": 32, "hair_x": 1}, "walls": False}]


def test_channel_rows_measure_the_error_of_ignoring_the_walls():
    rows = summarise([run_case(c) for c in _channel_cases()])
    ref = next(r for r in rows if r["label"] == "reference")
    free = next(r for r in rows if r["label"] == "free space" and r["rung"] == "bem")
    assert ref["walls"] is True and free["walls"] is False and ref["error"] is None and free["error"] is None
    # near the wall the swimmer turns (Ω != 0); in free space it cannot (symmetry)
    assert abs(ref["Omega"]) > 1e-3 and abs(free["Omega"]) < 1e-12
    assert free["rel_err"] == pytest.approx(abs(free["U"] - ref["U"]) / abs(ref["U"]))
    assert free["rel_err"] > 0.02  # the walls matter at a gap of 0.2 λ
    md = markdown(rows)
    assert "Channel scenes" in md and "**no**" in md


def test_auto_never_takes_a_wall_less_row_for_a_channel_scene(tmp_path):
    from flagenv.fidelity.auto import choose_auto

    rows = summarise([run_case(c) for c in _channel_cases()] + [run_case(c) for c in _cheap_cases()])
    for r in rows:  # make the wall-less rows look perfect and free: they must still never be chosen
        if r.get("walls") is False:
            r.update(rel_err=0.0, sign_error=False, wall_per_cycle_s=1e-9)
    path = tmp_path / "bench.json"
    path.write_text(json.dumps({"rows": rows}))
    near = SwimmerParams(H=0.125, Nm=16, mode="free", domain="channel", W=2.0, y0=0.55)
    pick = choose_fidelity(near, tolerance=10.0, bench_path=str(path))
    assert pick.fidelity == "bem" and pick.scene == "near wall"
    assert all(c[1] != "free space" for c in pick.candidates)
    assert choose_auto(near, {})[0] == "bem"
    # and a free-space swimmer is matched to free-space scenes only
    assert choose_fidelity(SwimmerParams(H=0.125, Nm=16), tolerance=10.0, bench_path=str(path)).scene == "H*=1/8"


def _cheap_cases():
    scene = {"scene": "H*=1/8", "A": 0.05, "L": 1.0, "H": 0.125, "Nm": 16, "Fm": 0.0}
    return [
        {**scene, "rung": "bem", "label": "reference", "res": {"n": 32, "hair_x": 1}},
        {**scene, "rung": "rft", "label": "coarse", "res": {"n": 32, "hair_x": 1}},
        {**scene, "rung": "envelope", "label": "-", "res": {}},
        {**scene, "rung": "surrogate", "label": "-", "res": {}},
    ]


def test_rows_carry_errors_speedups_and_sign_flags():
    rows = summarise([run_case(c) for c in _cheap_cases()])
    by = {r["rung"] if r["label"] != "reference" else "ref": r for r in rows}
    assert by["ref"]["rel_err"] == 0.0
    for k in ("rft", "envelope", "surrogate"):
        r = by[k]
        assert r["error"] is None and r["U"] > 0  # all three reverse at H* = 1/8
        assert r["rel_err"] == pytest.approx(abs(r["U"] - by["ref"]["U"]) / abs(by["ref"]["U"]))
        assert r["sign_error"] is False
        assert r["speedup"] > 1  # every reduced rung is cheaper than the BEM reference
    # the surrogate answers in well under a millisecond per cycle
    assert by["surrogate"]["wall_per_cycle_s"] < 1e-3
    assert "H*=1/8" in markdown(rows)


def test_a_failing_case_is_recorded_not_hidden():
    bad = {"scene": "x", "A": 0.05, "L": 1.0, "H": 0.3, "Nm": 16, "Fm": 0.0, "rung": "surrogate", "label": "-",
           "res": {}}
    r = run_case(bad)
    assert r["U"] is None and "OutOfGridError" in r["error"]


def test_auto_picks_the_cheapest_rung_within_tolerance(tmp_path):
    rows = summarise([run_case(c) for c in _cheap_cases()])
    path = tmp_path / "bench.json"
    path.write_text(json.dumps({"rows": rows}))
    p = SwimmerParams(H=0.12, Nm=16)
    loose = choose_fidelity(p, tolerance=10.0, bench_path=str(path))
    assert loose.fidelity == min((r for r in rows if r["label"] != "reference"),
                                 key=lambda r: r["wall_per_cycle_s"])["rung"]
    tight = choose_fidelity(p, tolerance=1e-9, bench_path=str(path))
    assert tight.fidelity == "bem" and "no rung" in tight.reason
    with pytest.raises(ValueError, match="tolerance"):
        choose_fidelity(p, tolerance=-1, bench_path=str(path))


def test_dask_local_cluster_gives_the_same_rows():
    import distributed
    cases = _cheap_cases()[1:3]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            got = execute(cases, dask_address=client, progress=False)
    local = execute(cases, workers=1, progress=False)
    key = lambda r: r["rung"]  # noqa: E731
    for a, b in zip(sorted(got, key=key), sorted(local, key=key)):
        assert a["U"] == b["U"]


def test_pareto_plot_labels_each_wrong_sign_group_with_its_scene(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    def row(scene, rung, label, err, wall, wrong):
        return {"scene": scene, "rung": rung, "label": label, "rel_err": err, "wall_per_cycle_s": wall,
                "sign_error": wrong}

    rows = [row("Fm=2", "rft", "coarse", 7.0, 5e-3, True), row("Fm=2", "rft", "fine", 7.1, 6e-3, True),
            row("Fm=2", "bem", "coarse", 20.0, 3e-2, True), row("H*=1/16", "envelope", "-", 6.0, 6e-6, True),
            row("H*=1/8", "bem", "default", 1e-3, 5e-2, False), row("H*=1/8", "bem", "reference", 0.0, 1.0, False)]
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)  # keep the figure to inspect it
    pareto_plot(rows, tmp_path / "p.png")
    ax = plt.gcf().axes[0]
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == ["Fm=2", "Fm=2", "H*=1/16"]  # one per (scene, rung) with a wrong sign, none for right signs
    assert (tmp_path / "p.png").stat().st_size > 5000
    plt.close(plt.gcf())


def test_plot_only_redraws_the_pareto_plot_from_the_shipped_rows(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "pareto.png"
    done = subprocess.run([sys.executable, str(root / "scripts" / "bench_fidelity.py"), "--plot-only", "--png",
                           str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "fidelity_bench.json" in done.stdout and out.stat().st_size > 5000
