"""The channel stiffness model (flagenv.fidelity.channel_stiffness): the
fit recovers known equivalent heights, the model keeps the channel's mirror
symmetry and the pose fold, refuses outside its range, is vectorised, the
per-row hidden state relaxes to the steady gait, the shipped model's
held-out record is the model's own, and a build survives a killed Dask
worker with the same numbers and no point lost."""
from __future__ import annotations

import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

from flagenv.fidelity import _build
from flagenv.fidelity import channel_stiffness as CS
from flagenv.fidelity.channel_map import load_free_rows, load_rows
from flagenv.fidelity.surrogate import OutOfGridError


@pytest.fixture(scope="module")
def model():
    return CS.load_default()


def test_fit_recovers_known_equivalent_heights():
    """A line whose 'FSI' gaits are the rigid table's at known lower-row
    heights: the fit returns those heights (to its 1/4096 λ search grid)
    and ρ = 0."""
    fr = load_free_rows()
    top = 0.12
    truth = dict(zip(CS.FM_NODES, np.linspace(0.12, 0.04, len(CS.FM_NODES))))
    line = {}
    for Fm, h in truth.items():
        c = {f: float(fr.interpolate(f, H_top=top, H_bottom=h).mean()) for f in ("U_t", "Omega_t", "power_t")}
        line[Fm] = {"U": c["U_t"], "Omega": c["Omega_t"], "power": c["power_t"]}
    fit = CS.fit_equivalent_rows(line, fr)
    assert abs(fit["H_top_of_line"] - top) < 2 * 0.125 / 4096
    for n in fit["nodes"]:
        assert abs(n["H_eff"] - truth[n["Fm"]]) < 2 * 0.125 / 4096, n
        assert abs(n["rho"]) < 2e-3
        assert n["err_U"] < 2e-3 and n["err_Omega"] < 2e-3


def test_pair_fit_recovers_known_pairs_and_fills_the_mirror():
    """Free-space 'FSI' gaits that are the rigid table's at known pairs of
    heights: the pair fit returns them (to its grid), the swapped node the
    swapped pair, and a model built on it is the rigid map at those heights."""
    fr = load_free_rows()
    F = CS.PAIR_NODES
    rng = np.random.default_rng(3)
    truth, grid = {}, {}
    for i in range(len(F)):
        for j in range(i, len(F)):
            h = (rng.uniform(0.03, 0.125),) * 2 if i == j else tuple(rng.uniform(0.03, 0.125, 2))
            truth[i, j] = h
            c = {f: float(fr.interpolate(f, H_top=h[0], H_bottom=h[1]).mean()) for f in ("U_t", "Omega_t", "power_t")}
            grid[F[i], F[j]] = {"U": c["U_t"], "Omega": c["Omega_t"], "power": c["power_t"]}
    fit = CS.fit_equivalent_pairs(grid, fr, U_scale=0.027, Omega_scale=0.034, n=257)
    tol = 2 * 0.125 / 256
    Ht, Hb = np.array(fit["H_top"]), np.array(fit["H_bottom"])
    for (i, j), (a, b) in truth.items():
        assert abs(Ht[i, j] - a) < tol and abs(Hb[i, j] - b) < tol, (i, j)
        assert Ht[j, i] == Hb[i, j] and Hb[j, i] == Ht[i, j]
    rmap = load_rows()
    spec = {"format": CS.MODEL_FORMAT, "fixed": dict(CS.CHANNEL_FIXED), "fit": fit}
    m = CS.ChannelStiffnessModel(spec, rmap)
    a, b = truth[1, 4]
    got = m.cycle_mean(F[1], F[4], 0.2, -0.3)
    want = rmap.cycle(H_top=float(Ht[1, 4]), H_bottom=float(Hb[1, 4]), eta=0.2, theta=-0.3)
    assert got["U"] == pytest.approx(want["U"], abs=1e-14) and got["Omega"] == pytest.approx(want["Omega"], abs=1e-14)
    # the hybrid (per-row heights plus the pair fit's correction) is the pair fit at its nodes and the
    # per-row fit plus a bilinear correction between them
    row = {"kind": "row", "nodes": [{"Fm": F_, "H_eff": 0.125 - 0.03 * k / 12, "rho": 0.01 * k}
                                    for k, F_ in enumerate(CS.FM_NODES)]}
    hyb = CS.ChannelStiffnessModel({**spec, "fit": CS.hybrid_fit(row, fit)}, rmap)
    for i in range(len(F)):
        for j in range(len(F)):
            ht, hb, ex = hyb.heights(F[i], F[j])
            assert ht == pytest.approx(Ht[i, j], abs=1e-12) and hb == pytest.approx(Hb[i, j], abs=1e-12)
            assert ex == pytest.approx(np.array(fit["rho"])[i, j], abs=1e-12)


def test_model_keeps_the_mirror_symmetry(model):
    """Rows swapped at (−η, −θ): U and P the same, V and Ω opposite (the
    rigid map's mirror with each row's own H_eff)."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        a, b = rng.uniform(math.log(0.01), math.log(10.0), 2)
        eta, th = rng.uniform(-0.95, 0.95), rng.uniform(-1.5, 1.5)
        m = model.cycle_mean(math.exp(a), math.exp(b), eta, th)
        w = model.cycle_mean(math.exp(b), math.exp(a), -eta, -th)
        assert w["U"] == pytest.approx(m["U"], abs=1e-12)
        assert w["P"] == pytest.approx(m["P"], abs=1e-12)
        assert w["V"] == pytest.approx(-m["V"], abs=1e-12)
        assert w["Omega"] == pytest.approx(-m["Omega"], abs=1e-12)


def test_pose_fold_is_the_rotation_by_pi(model):
    e, t = CS.fold_pose(np.array([0.3, 0.3, -0.2]), np.array([0.4 + math.pi, 0.4 - math.pi, -3.0]))
    assert np.allclose(e, [-0.3, -0.3, 0.2]) and np.allclose(t, [0.4, 0.4, -3.0 + math.pi])
    a = model.cycle_mean(0.1, 3.0, 0.3, 0.4)
    b = model.cycle_mean(0.1, 3.0, -0.3, 0.4 + math.pi)
    assert b == pytest.approx(a, abs=1e-14)


def test_rigid_limit_is_the_rigid_map(model):
    """Fm = 0.01 on both rows: the equivalent height is the hairs' own
    (1/8 λ within 1 %) and the model the rigid map's swimmer within 1 % of
    its U."""
    ht, hb, _ = model.heights(0.01, 0.01)
    assert float(ht) == pytest.approx(0.125, rel=0.01) and float(hb) == float(ht)
    rmap = load_rows()
    Om_max = model.spec["held_out"]["scales"]["max_abs_Omega"]
    for eta, th in ((0.0, 0.0), (0.4, 0.5), (-0.8, 1.2)):
        m = model.cycle_mean(0.01, 0.01, eta, th)
        r = rmap.cycle(H_top=0.125, H_bottom=0.125, eta=eta, theta=th)
        assert abs(m["U"] - r["U"]) < 0.01 * abs(r["U"]) + 1e-4
        assert abs(m["Omega"] - r["Omega"]) < 0.01 * Om_max


@pytest.mark.parametrize("point", [dict(Fm_top=0.005, Fm_bottom=1.0, eta=0.0, theta=0.0),
                                   dict(Fm_top=1.0, Fm_bottom=11.0, eta=0.0, theta=0.0),
                                   dict(Fm_top=1.0, Fm_bottom=float("nan"), eta=0.0, theta=0.0),
                                   dict(Fm_top=1.0, Fm_bottom=1.0, eta=1.2, theta=0.0)])
def test_refuses_outside_its_range(model, point):
    with pytest.raises(OutOfGridError):
        model.cycle_mean(**point)


def test_vectorised_equals_scalar(model):
    rng = np.random.default_rng(2)
    Ft, Fb = np.exp(rng.uniform(math.log(0.01), math.log(10.0), (2, 7)))
    E, T = rng.uniform(-0.9, 0.9, 7), rng.uniform(-3.0, 3.0, 7)
    v = model.cycle_mean(Ft, Fb, E, T, per_phase=True)
    for i in range(7):
        s = model.cycle_mean(Ft[i], Fb[i], E[i], T[i], per_phase=True)
        for k in ("U", "V", "Omega", "P"):
            assert v[k][i] == pytest.approx(s[k], abs=1e-15)
        assert np.allclose(v["U_t"][i], s["U_t"]) and np.mean(s["U_t"]) == pytest.approx(s["U"], abs=1e-15)


PARAMS = {"tau": {"softening": 0.7, "stiffening": 0.15}, "k_U": {"softening": -4e-4, "stiffening": -8e-4},
          "k_V": {"softening": 1e-4, "stiffening": 2e-4}, "k_Omega": {"softening": 1.8e-3, "stiffening": 2.2e-3}}


@pytest.mark.parametrize("kind", ["row", "pair", "hybrid"])
def test_scalar_heights_equal_the_vectorised(model, kind):
    m = CS.ChannelStiffnessModel(model.spec, model.map, kind=kind)
    rng = np.random.default_rng(4)
    for a, b in np.exp(rng.uniform(math.log(0.01), math.log(10.0), (20, 2))).tolist() + [[0.01, 10.0], [10.0, 10.0]]:
        assert m.heights1(a, b) == pytest.approx(tuple(float(v) for v in m.heights(a, b)), abs=1e-14)
    with pytest.raises(OutOfGridError):
        m.heights1(0.009, 1.0)
    with pytest.raises(OutOfGridError):
        m.heights1(1.0, float("nan"))


def test_row_hair_state_rate_term_is_exact_and_mirrored(model):
    """Softening the lower row: quasi-static jumps to the new gait; with
    the rate term the first beat's excess over it is the exact beat mean
    s k Δφ (1 − e^{−1/τ}) (s = −1 for Ω, V of the lower row, +1 for U), and
    the state settles on the new gait; the same switch on the upper row at
    the mirrored pose gives the mirrored record."""
    a, b, pose = (0.01, 0.01), (0.01, 10.0), (0.3, 0.4)
    qs = CS.RowHairState(model, mode="quasi_static").beats(a, b, *pose, 3)
    st = CS.RowHairState(model, PARAMS, mode="rate")
    rec = st.beats(a, b, *pose, 30, substeps=8)
    ub = model.cycle_mean(*b, *pose)
    assert qs["Omega"] == pytest.approx([ub["Omega"]] * 3, abs=1e-15)
    dphi, tau = math.log(10.0 / 0.01), PARAMS["tau"]["softening"]
    for f, s_ in (("U", 1.0), ("V", -1.0), ("Omega", -1.0)):
        want = s_ * PARAMS["k_" + f]["softening"] * dphi * (1 - math.exp(-1 / tau))
        assert rec[f][0] - ub[f] == pytest.approx(want, rel=1e-9)
        assert rec[f][-1] == pytest.approx(ub[f], abs=1e-9)
    mir = st.beats(a[::-1], b[::-1], -pose[0], -pose[1], 3, substeps=8)
    for f, s_ in (("U", 1.0), ("V", -1.0), ("Omega", -1.0), ("P", 1.0)):
        assert mir[f] == pytest.approx([s_ * x for x in rec[f][:3]], abs=1e-12)


def test_fit_rate_terms_recovers_synthetic_steps():
    """Step records made by the rate model itself (one per direction, one
    row each): the fit returns their τ (to its grid) and k."""
    steps = []
    for (a, b), top in (((0.01, 3.0), False), ((3.0, 0.05), True)):
        d = "softening" if b > a else "stiffening"
        dphi, tau = math.log(b / a), PARAMS["tau"][d]
        x = CS._beat_rates(dphi, tau, 8)
        settled = {"U": 0.02, "V": 0.003, "Omega": -0.01}
        sign = {"U": 1.0, "V": 1.0 if top else -1.0, "Omega": 1.0 if top else -1.0}
        beat = {f: (settled[f] + sign[f] * PARAMS["k_" + f][d] * x).tolist() for f in ("U", "V", "Omega")}
        pt = {"Fm_top_a": a if top else 0.1, "Fm_top_b": b if top else 0.1,
              "Fm_bottom_a": 0.1 if top else a, "Fm_bottom_b": 0.1 if top else b, "eta": 0.0, "theta": 0.0}
        steps.append({"point": pt, "beat": beat, "settled_b": settled})
    fit = CS.fit_rate_terms(steps, 0.07, 0.12)
    for d in ("softening", "stiffening"):
        assert fit["tau"][d] == pytest.approx(PARAMS["tau"][d], rel=0.02)
        for f in ("U", "V", "Omega"):
            assert fit["k_" + f][d] == pytest.approx(PARAMS["k_" + f][d], rel=0.03)


def test_shipped_held_out_record_is_the_models(model):
    """The shipped held-out table: ≥ 16 poses, near the walls included,
    body frame, and its model columns are what the model gives now."""
    spec = model.spec
    assert spec["provenance"]["frame"] == "body"
    assert spec["provenance"]["git_commit"] and spec["provenance"]["build_command"]
    rows = spec["held_out"]["per_point"]
    assert len(rows) >= 16 and max(abs(r["point"]["eta"]) for r in rows) >= 0.85
    assert spec["held_out"]["inner"]["count"] >= 16
    sc = spec["held_out"]["scales"]
    for r in rows:
        p = r["point"]
        m = model.cycle_mean(p["Fm_top"], p["Fm_bottom"], p["eta"], p["theta"])
        assert m["U"] == pytest.approx(r["U_model"], abs=1e-12)
        assert m["Omega"] == pytest.approx(r["Omega_model"], abs=1e-12)
        assert abs(m["Omega"] - r["Omega_fsi"]) / sc["max_abs_Omega"] == pytest.approx(r["err_Omega"], abs=1e-12)


def test_missing_model_names_the_build_command(tmp_path):
    with pytest.raises(FileNotFoundError, match="build_channel_stiffness"):
        CS.ChannelStiffnessModel.load(tmp_path / "none.json")


@pytest.mark.slow
def test_killed_worker_loses_no_point(tmp_path):
    """Kill one of two Dask worker processes in the middle of a build (the
    builder's solve_stage, a cheap solve): the build finishes with every
    point, each one's numbers those of an undisturbed solve, and the store
    holds every point; a rerun solves nothing."""
    from dask.distributed import Client, LocalCluster

    pts = [{"Fm_top": a, "Fm_bottom": b, "eta": e, "theta": 0.1}
           for a in (0.01, 1.0) for b in (0.1, 10.0) for e in (-0.5, 0.0, 0.25, 0.5)]
    fixed = {"sleep_s": 0.25}
    store = tmp_path / "points.jsonl"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    killed = {}

    def killer():
        t0 = time.time()
        while time.time() - t0 < 60:
            n = sum(1 for _ in open(store)) - 1 if store.exists() else 0
            if n >= 4:
                pid = next(iter(client.run(os.getpid).values()))
                os.kill(pid, signal.SIGKILL)
                killed["pid"], killed["after"] = pid, n
                return
            time.sleep(0.05)

    th = threading.Thread(target=killer)
    th.start()
    try:
        done, stats = CS.solve_stage(pts, fixed, axes=CS.GAIT_AXES, store_format="test-kill/1",
                                     solve=CS.synthetic_solve, client=client, store=store, progress=False)
    finally:
        th.join()
        client.close()
        cluster.close()
    assert killed and killed["after"] < len(pts), "the worker was not killed mid-build"
    assert stats["computed"] == len(pts) and len(done) == len(pts)
    for p in pts:
        r = done[_build.point_key(p, CS.GAIT_AXES)]
        ref = CS.synthetic_solve({}, p)
        assert r["U"] == ref["U"] and r["Omega"] == ref["Omega"]
    lines = [json.loads(x) for x in open(store)][1:]
    assert {_build.point_key(r["point"], CS.GAIT_AXES) for r in lines} == {_build.point_key(p, CS.GAIT_AXES)
                                                                           for p in pts}
    again, st2 = CS.solve_stage(pts, fixed, axes=CS.GAIT_AXES, store_format="test-kill/1", solve=CS.synthetic_solve,
                                client="unused-address", store=store, progress=False)
    assert st2["computed"] == 0 and st2["reused"] == len(pts)
