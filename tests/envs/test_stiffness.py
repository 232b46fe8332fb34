"""action_mode "stiffness" and "both" (flagenv/envs/base.py, backends.py,
vector.py): spaces and checkers, the fixed-material convention, the two
clocks (the material's lag, the hairs' relaxation), fsi in the loop on a
coarse swimmer, bad input, solver failures, pickling and the vector entry
point.  The transient/quasistatic fidelities run on the synthetic data of
conftest.py (test data, not physics) until the FSI-built tables ship."""
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from flagenv.envs import ENV_IDS, EnvSolverError
from flagenv.physics.errors import ConvergenceError, SolverError

from .conftest import SYN_K, SYN_TAU

# a coarse swimmer for fsi in the loop: 16 elements/λ, 3 per hair, Nm = 8, 16 steps per beat
FSI_COARSE = {"n_per_wavelength": 16, "n_per_hair": 3, "Nm": 8, "steps_per_cycle": 16}
FSI_KW = {"fidelity": "fsi", "Fm_range": (0.05, 0.5), "fsi_options": FSI_COARSE}


def make(env_id="flagenv/Reach-v0", **kw):
    return gym.make(env_id, **kw)


@pytest.mark.parametrize("mode", ["stiffness", "both"])
@pytest.mark.parametrize("fidelity", ["transient", "quasistatic"])
def test_checkers_pass_without_warnings(env_id, mode, fidelity, flex_data):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(env_id, action_mode=mode, fidelity=fidelity, **flex_data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["stiffness", "both"])
def test_checkers_pass_on_fsi_in_the_loop(mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    kw = dict(FSI_KW, H_min=0.0625) if mode == "both" else FSI_KW
    env = make("flagenv/ReachContinuous-v0", action_mode=mode, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env, warn=True)


def test_render_in_stiffness_mode(flex_data):
    env = make(action_mode="stiffness", render_mode="rgb_array", **flex_data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


def test_spaces_and_levels(flex_data):
    e = make(action_mode="stiffness", **flex_data).unwrapped
    assert e.action_space == gym.spaces.Discrete(5) and e.observation_space.shape == (5,)
    np.testing.assert_allclose(np.exp(e._S_levels), np.geomspace(0.01, 10.0, 5))  # log scale
    assert e.decode_action(4) == (e.H_max, pytest.approx(math.log(10.0)))
    c = make("flagenv/ShuttleContinuous-v0", action_mode="stiffness", **flex_data).unwrapped
    assert c.action_space.shape == (1,)
    assert c.decode_action(np.array([0.0], np.float32))[1] == pytest.approx(0.5 * (math.log(0.01) + math.log(10)))
    b = make(action_mode="both", n_stiffness_levels=3, **flex_data).unwrapped
    assert b.action_space == gym.spaces.MultiDiscrete([5, 3]) and b.observation_space.shape == (7,)
    H, S = b.decode_action(np.array([2, 1]))
    assert H == pytest.approx(0.0625) and math.exp(S) == pytest.approx(math.sqrt(0.1))
    bc = make("flagenv/ReachContinuous-v0", action_mode="both", **flex_data).unwrapped
    assert bc.action_space.shape == (2,)
    H, S = bc.decode_action(np.array([1.0, -1.0], np.float32))
    assert H == pytest.approx(bc.H_max) and math.exp(S) == pytest.approx(0.01)
    for bad in (5, np.array([1, 1]), 1.5):
        with pytest.raises(ValueError, match="not in"):
            e.decode_action(bad)
    for bad in (np.array([5, 0]), np.array([1]), np.array([0.5, 0.5])):
        with pytest.raises(ValueError, match="not in"):
            b.decode_action(bad)


def test_fixed_material_convention(flex_data):
    """In "both" the commands are H and the material's Fm_ref at H_ref; the
    hair's Fm is Fm_ref (H/H_ref)^3 (EI fixed), and what the swimmer feels
    is read at that Fm."""
    e = make(action_mode="both", channel_length=40.0, switch_time=0.01, stiffness_time=0.01,
             fidelity="quasistatic", **flex_data).unwrapped
    e.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = e.step(np.array([2, 4]))  # H = H_max / 2, Fm_ref = 10 at H_ref = H_max
    assert info["H"] == pytest.approx(0.0625) and info["Fm_ref"] == pytest.approx(10.0)
    assert info["Fm"] == pytest.approx(10.0 / 8.0)  # halving the height divides Fm by 8
    c = e.backend.table.cycle(H=0.0625, Fm=10.0 / 8.0)
    assert info["U"] == pytest.approx(c["U"], rel=1e-9)
    assert info["hidden"]["Fm_eff"] == pytest.approx(10.0 / 8.0)
    # stiffness mode: the command is the Fm at the fixed height itself
    s = make(action_mode="stiffness", H_fixed=0.1, stiffness_time=0.01, fidelity="quasistatic", **flex_data).unwrapped
    s.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = s.step(2)
    assert info["Fm"] == pytest.approx(math.sqrt(0.1)) and info["H"] == 0.1


def test_fixed_material_in_the_fsi_loop():
    """A height change keeps EI (the material): Fm scales as H^3 in the solver."""
    from flagenv.physics.fsi import bending_rigidity

    e = make(action_mode="both", H_min=0.0625, switch_time=0.01, stiffness_time=0.01, **FSI_KW).unwrapped
    e.reset(seed=0)
    s0 = e.backend.solver
    EI0 = bending_rigidity(s0.params, s0.Fm)
    _, _, _, _, info = e.step(np.array([0, 0]))  # same commands: nothing changes
    e.step(np.array([4, 0]))  # H_min -> H_max at the stiffest material
    s1 = e.backend.solver
    assert s1.params.H == pytest.approx(e.H_max)
    assert bending_rigidity(s1.params, s1.Fm) == pytest.approx(EI0, rel=1e-6)
    assert s1.Fm == pytest.approx(s0.Fm * (e.H_max / 0.0625) ** 3, rel=1e-6)


def test_two_clocks_material_lag_and_hair_relaxation(flex_data):
    """The material reaches its new rigidity with stiffness_time (env
    parameter); the hairs follow with the calibrated tau (physics).  With a
    fast material the transient model's hidden state relaxes as
    exp(-t/tau_softening), and its U is the quasi-static U plus k dφ/dt,
    which over a whole step is k Δφ / T_step (k constant in the synthetic
    model); the quasi-static model follows the material."""
    kw = dict(action_mode="stiffness", channel_length=40.0, stiffness_time=1e-6, **flex_data)
    tr = make(fidelity="transient", **kw).unwrapped
    qs = make(fidelity="quasistatic", **kw).unwrapped
    a, b = math.log(0.01), math.log(10.0)
    for e in (tr, qs):
        e.reset(seed=0)
    for d in ("softening", "stiffening"):
        assert tr.backend.hair.params.tau_at(d, 0.0) == pytest.approx(SYN_TAU[d], rel=1e-12)
    phi_prev = a
    for n in range(1, 6):
        _, _, _, _, it = tr.step(4)  # softening: 0.01 -> 10
        _, _, _, _, iq = qs.step(4)
        assert it["Fm_ref"] == pytest.approx(10.0) and iq["Fm_ref"] == pytest.approx(10.0)  # the material
        phi = b + (a - b) * math.exp(-n / SYN_TAU["softening"])
        assert math.log(it["hidden"]["Fm_eff"]) == pytest.approx(phi, rel=1e-4)
        assert iq["hidden"]["Fm_eff"] == pytest.approx(10.0)
        assert it["U"] - iq["U"] == pytest.approx(SYN_K["softening"] * (phi - phi_prev), rel=1e-4)
        phi_prev = phi
    # a slow material: its own lag sets the pace, the hairs follow it (both models)
    slow = make(fidelity="quasistatic", **{**kw, "stiffness_time": 5.0}).unwrapped
    slow.reset(seed=0)
    _, _, _, _, i1 = slow.step(4)
    assert math.log(i1["Fm_ref"]) == pytest.approx(b + (a - b) * math.exp(-1 / 5.0), rel=1e-9)
    # stiffening is faster than softening in the synthetic rates, with its own k
    for _ in range(30):
        _, _, _, _, it = tr.step(4)
    phi0 = math.log(it["hidden"]["Fm_eff"])
    _, _, _, _, back = tr.step(0)
    _, _, _, _, bq = qs.step(0)
    phi1 = a + (phi0 - a) * math.exp(-1 / SYN_TAU["stiffening"])
    assert math.log(back["hidden"]["Fm_eff"]) == pytest.approx(phi1, rel=1e-4)
    assert back["U"] - bq["U"] == pytest.approx(SYN_K["stiffening"] * (phi1 - phi0), rel=1e-4)


def test_the_fit_simulates_the_envs_own_steps(flex_data):
    """The calibration's drives (transient.Drive) reproduce the env's U per
    step exactly: a step response (a fast material: the switch is a step in
    Fm) through ``row_drive``, and a switching sequence with the material's
    lag through ``model_error.sequence_drive``.  A fit through another
    discretisation would calibrate another model."""
    from flagenv.envs.model_error import sequence_drive, switching_sequences
    from flagenv.fidelity.transient import row_drive

    env = make(action_mode="stiffness", fidelity="transient", channel_length=40.0, stiffness_time=1e-9,
               **flex_data).unwrapped
    env.reset(seed=0)
    for _ in range(30):
        env.step(0)  # settled at Fm = 0.01
    U = np.array([env.step(4)[4]["U"] for _ in range(6)])  # softening to 10
    b = env.backend
    row = {"kind": "Fm", "H_a": env.H_fixed, "H_b": env.H_fixed, "Fm_a": 0.01, "Fm_b": 10.0, "U_b": 0.0,
           "U_beat": [0.0] * 6}
    d = row_drive(b.table, [row], 6)
    # the material's lag of 1e-9 T leaves 4e-9 of the jump in the first substep: agreement to ~1e-9
    np.testing.assert_allclose(d.simulate(b.hair)[0], U, rtol=1e-7, atol=1e-15)
    # a sequence with a slow material
    kw = dict(action_mode="stiffness", channel_length=1000.0, stiffness_time=1.0, **flex_data)
    e2 = make(fidelity="transient", **kw).unwrapped
    seqs = switching_sequences(e2.action_space, 2, 15, seed=3)
    U2 = []
    for k, acts in enumerate(seqs):
        e2.reset(seed=k)
        U2.append([e2.step(a)[4]["U"] for a in acts])
    res = {"env_id": "flagenv/Reach-v0", "env_kwargs": kw, "sequences": 2, "steps": 15, "seed": 3,
           "U_traces": [{"fsi": u} for u in U2]}
    d2 = sequence_drive(res)
    np.testing.assert_allclose(d2.simulate(e2.backend.hair), np.array(U2), rtol=1e-12, atol=1e-15)
    assert d2.targets.shape == (2, 15 * e2.n_substeps)


def test_fsi_reset_is_the_settled_gait():
    """Holding the initial command, fsi in the loop swims the settled
    periodic gait of fsi_cache every beat."""
    from flagenv.physics.fsi_cache import settled_state

    e = make(action_mode="stiffness", **FSI_KW).unwrapped
    e.reset(seed=0)
    _, info0 = settled_state(e.backend.params_at(e.H_max), 0.05, 16)
    for _ in range(2):
        _, _, _, _, info = e.step(0)
        assert info["U"] == pytest.approx(info0["U"], rel=1e-6, abs=1e-9)
    assert info["model"] == "fsi" and info["fidelity"] == "fsi"
    st = e.solver_stats()
    assert st["env_steps"] == 2 and st["steps_per_s"] > 0 and st["fsi_steps"] == 2 * 16


def test_bad_input_one_line_value_errors(flex_data):
    cases = [
        (dict(action_mode="stiffness", Fm_range=(0.01, 1000.0), **flex_data), r"Fm_range=.*\[0\.001, 100\]"),
        (dict(action_mode="both", Fm_range=(0.01, 10.0), H_max=0.25, H_ref=0.05, **flex_data), r"Fm_range.*H_ref"),
        (dict(action_mode="stiffness", fidelity="bem"), r"fidelity='bem' has rigid hairs.*transient"),
        (dict(action_mode="both", fidelity="rft"), r"fidelity='rft' has rigid hairs"),
        (dict(action_mode="stiffness", fidelity="surrogate"), r"fidelity='surrogate' has rigid hairs"),
        (dict(action_mode="both", action_type=("discrete", "continuous")), r"action_type=.*mix"),
        (dict(action_mode="both", action_type="mixed"), r"action_type='mixed'.*mix"),
        (dict(action_mode="height", fidelity="transient"), r"fidelity='transient'.*height"),
        (dict(action_mode="stiffness", Fm=2.0, **flex_data), r"Fm=2\.0"),
        (dict(action_mode="stiffness", on_solver_error="ignore", **flex_data), r"on_solver_error"),
        (dict(on_solver_error="truncate"), r"on_solver_error='truncate'.*height"),
        (dict(action_mode="both", fidelity="fsi", fsi_options=FSI_COARSE), r"H_min=0\.0.*fsi"),
        (dict(action_mode="stiffness", Fm_range=(1.0, 0.1), **flex_data), r"Fm_range"),
        (dict(action_mode="stiffness", n_stiffness_levels=1, **flex_data), r"n_stiffness_levels"),
    ]
    for kw, match in cases:
        with pytest.raises(ValueError, match=match) as e:
            make(**kw)
        assert "\n" not in str(e.value), kw


def _failing(backend, after):
    """Make the backend's substep raise a SolverError after ``after`` calls."""
    orig = backend.substep
    count = {"n": 0}

    def sub(*a):
        count["n"] += 1
        if count["n"] > after:
            raise ConvergenceError("injected failure", t=0.0)
        return orig(*a)

    backend.substep = sub


def test_solver_failure_raises_with_state_or_truncates(flex_data):
    e = make(action_mode="stiffness", **flex_data).unwrapped
    e.reset(seed=0)
    e.step(1)
    _failing(e.backend, 2)
    with pytest.raises(EnvSolverError, match="injected") as err:
        e.step(3)
    st = err.value.state
    assert st["n_steps"] == 1 and st["Fm_ref_cmd_new"] == pytest.approx(math.exp(e._S_levels[3]))
    assert st["kwargs"]["action_mode"] == "stiffness" and "hidden" in st
    t = make(action_mode="stiffness", on_solver_error="truncate", **flex_data)
    t.reset(seed=0)
    _failing(t.unwrapped.backend, 0)
    obs, r, term, trunc, info = t.step(2)
    assert trunc and not term and r == 0.0 and "injected" in info["solver_failure"]["error"]
    assert info["solver_failure"]["state"]["n_steps"] == 0 and t.unwrapped.solver_stats()["solver_failures"] == 1
    assert t.observation_space.contains(obs)


def test_fsi_failure_carries_the_fsi_state():
    e = make(action_mode="stiffness", on_solver_error="truncate", **FSI_KW).unwrapped
    e.reset(seed=0)
    e.step(0)
    start = e.backend.solver.get_state()
    s = e.backend.solver
    orig = s.advance
    calls = {"n": 0}

    def adv(span, **k):
        calls["n"] += 1
        if calls["n"] > 1:
            raise SolverError("injected", t=s.t)
        return orig(span, **k)

    s.advance = adv
    _, _, _, trunc, info = e.step(4)
    assert trunc
    fs = info["solver_failure"]["state"]["fsi_state"]
    assert fs.same_as(start)  # the state at the start of the failed step reproduces it
    assert e.backend.solver.get_state().same_as(start)


def test_pickle_continues_the_trajectory(flex_data):
    e = make(action_mode="both", fidelity="transient", **flex_data).unwrapped
    e.reset(seed=3)
    for a in ([4, 4], [2, 0], [3, 1]):
        e.step(np.array(a))
    e2 = pickle.loads(pickle.dumps(e))
    for a in ([0, 4], [4, 2]):
        o1, r1, *_ , i1 = e.step(np.array(a))
        o2, r2, *_ , i2 = e2.step(np.array(a))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and i1["hidden"] == i2["hidden"]


def test_height_mode_pickles_as_before():
    """The stiffness modes' arguments stay out of a height-mode env's
    recorded kwargs (its pickles and EnvSolverError states are unchanged)."""
    e = make().unwrapped
    assert not any(k in e._ezpickle_kwargs for k in ("Fm_range", "stiffness_time", "on_solver_error"))
    assert e._ezpickle_kwargs["fidelity"] == "surrogate"


@pytest.mark.parametrize("mode, env_id", [("stiffness", "flagenv/Reach-v0"), ("both", "flagenv/ShuttleContinuous-v0"),
                                          ("both", "flagenv/Reach-v0")])
@pytest.mark.parametrize("bps", [1.0, 0.5])
def test_vector_entry_point_matches_sync(mode, env_id, bps, flex_data):
    kw = dict(action_mode=mode, beats_per_step=bps, fidelity="transient", **flex_data)
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    syn = gym.make_vec(env_id, num_envs=3, vectorization_mode="sync", **kw)
    o1, i1 = vec.reset(seed=5)
    o2, i2 = syn.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    vec.action_space.seed(1)
    for _ in range(150 if env_id.startswith("flagenv/Reach") else 60):
        a = vec.action_space.sample()
        r1, r2 = vec.step(a), syn.step(a)
        np.testing.assert_allclose(r1[0], r2[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r1[1], r2[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        m = r2[4]["_hidden"]
        np.testing.assert_allclose(r1[4]["hidden"]["Fm_eff"][m], r2[4]["hidden"]["Fm_eff"][m], rtol=1e-9)
    assert set(r2[4]) <= set(r1[4]), set(r2[4]) - set(r1[4])


def test_vector_entry_point_refuses_fsi():
    with pytest.raises(ValueError, match="sync"):
        gym.make_vec("flagenv/Reach-v0", num_envs=2, vectorization_mode="vector_entry_point", action_mode="stiffness",
                     **FSI_KW)


def test_every_task_id_takes_the_modes(flex_data):
    for env_id in ENV_IDS:
        for mode in ("stiffness", "both"):
            e = make(env_id, action_mode=mode, **flex_data)
            e.reset(seed=0)
            _, _, _, _, info = e.step(e.action_space.sample())
            assert info["fidelity"] == "transient" and info["model"] == "transient"


@pytest.mark.slow
def test_reduced_models_against_fsi_in_the_loop_coarse(tmp_path):
    """End to end on a coarse swimmer: the (H, Fm) map from the FSI, the
    step responses from the FSI (flagenv.fidelity.step_response), a
    transient model fitted to them, and the transient and quasi-static models against fsi in the loop on random
    switching sequences: per-beat U within 10 % of the FSI's RMS U and the
    distance within 2 % of the path (on this swimmer, at Fm <= 1, the hairs
    settle within a beat, so the two models are close; the shipped data
    decide how far apart they are at the floppy end)."""
    import distributed

    from flagenv.fidelity import step_response as SR
    from flagenv.fidelity import stiffness_map as SM

    fixed = dict(A=0.05, L=1.0, Nm=8, mode="paper", domain="finite", n_per_wavelength=16, phases=16,
                 log_length=10.0, n_per_hair=3, fsi={})
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        with distributed.Client(cl) as c:
            table, _ = SM.build_stiffness_map(grid={"H": (0.0625, 0.125, 2), "Fm": (0.05, 1.0, 3)}, fixed=fixed,
                                              client=c, progress=False)
    table.save(tmp_path / "map.json")
    sw = {k: fixed[k] for k in SM.SWIMMER_KEYS}
    rows = [SR.run_step(sw, {"kind": "Fm", "H_a": 0.125, "H_b": 0.125, "Fm_a": a, "Fm_b": b}, steps_per_cycle=16,
                        max_beats=30) for a, b in ((0.05, 1.0), (1.0, 0.05))]
    import json

    from flagenv.fidelity.transient import fit_transient, row_drive

    params, report = fit_transient(table, [row_drive(table, rows, 8)], np.log([0.05, 1.0]))
    rep = report["drives"]["step responses"]
    assert rep["rms_U_transient"] <= rep["rms_U_quasistatic"]  # the fit starts from no rate term, so never worse
    params.provenance = {"swimmer": sw}
    params.save(tmp_path / "tm.json")
    from flagenv.envs.model_error import model_error, rescore, table as error_table

    args = dict(n_sequences=2, n_steps=20, seed=1, fsi_kwargs={"fsi_options": dict(FSI_COARSE)},
                Fm_range=(0.05, 1.0), n_stiffness_levels=3, stiffness_time=0.25,
                stiffness_map=str(tmp_path / "map.json"), transient_model=str(tmp_path / "tm.json"))
    res = model_error(store=str(tmp_path / "fsi.jsonl"), **args)
    again = model_error(store=str(tmp_path / "fsi.jsonl"), **args)  # the fsi sequences come from the store
    assert (again["fsi_stats"]["sequences_reused"], again["fsi_stats"]["sequences_solved"]) == (2, 0)
    assert again["U_traces"] == res["U_traces"]
    # an unfinished run: score what the store holds, solve nothing
    lines = (tmp_path / "fsi.jsonl").read_text().splitlines()
    (tmp_path / "half.jsonl").write_text("\n".join([lines[0], next(ln for ln in lines[1:] if '"sequence": 1' in ln)]))
    half = model_error(store=str(tmp_path / "half.jsonl"), partial=True, **args)
    assert half["scored"] == [1] and half["sequences_scored"] == 1 and half["fsi_stats"]["sequences_solved"] == 0
    assert half["U_traces"][0] == res["U_traces"][1]
    for m in ("transient", "quasistatic"):
        e = res["models"][m]
        assert e["rms_U_rel"] < 0.1 and e["distance_rel_max"] < 0.02, (m, e)
        assert e["rms_U_mean"] > 0  # the models are not the fsi itself
    assert "| transient |" in error_table(res) and res["fsi_stats"]["env_steps"] == 2 * 20
    # rescoring against the saved fsi traces: unchanged models give the same errors; another table other ones
    same = rescore(json.loads(json.dumps(res)))
    assert same["models"]["transient"]["rms_U_mean"] == res["models"]["transient"]["rms_U_mean"]
    assert same["U_traces"][1]["fsi"] == res["U_traces"][1]["fsi"]


def test_a_transient_model_of_another_swimmer_is_refused(flex_data, tmp_path):
    import json

    d = json.loads(open(flex_data["transient_model"]).read())
    d["provenance"]["swimmer"]["Nm"] = 8
    p = tmp_path / "tm.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"transient_model=.*Nm=8.*Nm=16"):
        make(action_mode="stiffness", stiffness_map=flex_data["stiffness_map"], transient_model=str(p))


def test_fsi_env_pickles_with_its_fsi_state():
    e = make(action_mode="stiffness", **FSI_KW).unwrapped
    e.reset(seed=0)
    e.step(3)
    e2 = pickle.loads(pickle.dumps(e))
    assert e2.backend.solver.get_state().same_as(e.backend.solver.get_state())
    a, b = e.step(1), e2.step(1)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[4]["U"] == b[4]["U"]


def test_fsi_stiffness_mode_solves_the_fixed_height_itself():
    """No height quantisation at a fixed height: the solver runs at H_fixed,
    and the Fm command is the hairs' Fm there."""
    e = make(action_mode="stiffness", H_fixed=0.1234, stiffness_time=1e-6, **FSI_KW).unwrapped
    e.reset(seed=0)
    e.step(2)
    s = e.backend.solver
    assert s.params.H == 0.1234
    assert s.Fm == pytest.approx(math.sqrt(0.05 * 0.5), rel=1e-6)  # level 2 of 5 between 0.05 and 0.5 in ln Fm


def test_the_shipped_transient_model_beats_quasistatic_on_held_out_fsi_sequences():
    """The shipped model against the shipped fsi traces of the 20 held-out
    switching sequences (seed 12345, not in the fit): replayed through the
    env's own substeps, its RMS U error is under half the quasi-static
    model's on every sequence (docs/envs.md: 1.4 % against 4.4 %)."""
    import json

    from flagenv.envs.model_error import sequence_drive
    from flagenv.fidelity.transient import DATA_DIR, HairModel, load_transient_model

    with open(DATA_DIR / "fsi_heldout_sequences.json") as fh:
        res = json.load(fh)
    assert res["seed"] != load_transient_model().provenance["calibrated_on"]["training_sequences"]["seed"]
    d = sequence_drive(res)
    env = make(action_mode="stiffness", fidelity="transient").unwrapped
    rms = {}
    for name, model in (("transient", env.backend.hair), ("quasistatic", HairModel(env.backend.table, "quasistatic"))):
        rms[name] = np.sqrt(np.mean((d.simulate(model) - d.U_beat) ** 2, axis=1))
    assert rms["transient"].shape == (20,)
    assert np.all(rms["transient"] < 0.5 * rms["quasistatic"]), rms
