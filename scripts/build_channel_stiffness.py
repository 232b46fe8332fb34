"""Build the channel stiffness model (``flagenv.fidelity.channel_stiffness``):
the equivalent rigid row fitted on a free-space FSI line, measured against
held-out FSI periodic gaits in the channel, and the per-row hidden state
against channel FSI step responses.

    nice -n 19 python scripts/build_channel_stiffness.py [--workers 2] [--dask ADDRESS]
        [--inner 16] [--outer 8] [--seed 2026] [--store-dir runs/channel_stiffness] [--out FILE]
    python scripts/build_channel_stiffness.py --report [--markdown]   # the tables of the shipped model

Five stages, each a set of Dask tasks (a LocalCluster of ``--workers``
single-threaded workers by default, or the scheduler at ``--dask``) with its
own resumable JSON-lines store under ``--store-dir`` (a rerun solves only
what is missing):

1. ``free``: FSI periodic gaits in free space: the upper row stiff
   (Fm = 0.01) and the lower row on the 13 quarter decades 0.01 … 10 (the
   row fit), every pair of the 7 half decades (the pair fit), and four
   pairs of two elastic rows (checks);
2. ``heldout``: FSI periodic gaits in the channel (W = 2) at ``--inner``
   poses with |η| ≤ 0.5 and ``--outer`` with 0.5 < |η| ≤ 0.9, rows drawn
   from the environments' five stiffness levels (``held_out_points``);
3. ``steps``: four step responses in the channel (one row's Fm switched;
   two fit the rate term, two check it);
3b. ``sequences``: three switching sequences with ``FlexibleFSI`` in the loop
   (held out from every fit);
4. ``rigid``: ``ChannelBEM`` with rigid rows at every held-out point's
   equivalent pair, for every kind (the model's error split into the
   equivalent row's and the rigid map's interpolation).

Between stages 3 and 4 it fits three kinds of equivalent rigid row: per row
(H_eff(Fm), ρ(Fm): ``fit_equivalent_rows``), per pair
(``fit_equivalent_pairs``) and per row with the pair fit's correction
(``hybrid_fit``); after them it scores each on the held-out
gaits and the hidden state on the step responses, and writes the model with its provenance (git commit, command,
wall times) to ``--out`` (default flagenv/fidelity/data/channel_stiffness.json),
the kind with the smallest worst held-out error at |η| ≤ 0.5 as the default
(a choice among three fits: no parameter is fitted to the held-out gaits).
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import datetime as dt
import json
import math
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import flagenv  # noqa: E402
from flagenv.fidelity import _build  # noqa: E402
from flagenv.fidelity import channel_stiffness as CS  # noqa: E402
from flagenv.fidelity.channel_map import (ETA_AXES, FREE_ROWS_MAP, ROWS_MAP, load_free_rows, load_rows,  # noqa: E402
                                          solve_point)

FREE_CHECKS = ((0.0562341, 1.77828), (0.316228, 10.0), (1.77828, 1.77828), (10.0, 0.0562341))
STEPS = ({"Fm_top_a": 0.01, "Fm_bottom_a": 0.01, "Fm_top_b": 0.01, "Fm_bottom_b": 1.7782794100389228,
          "eta": 0.3, "theta": 0.4},
         {"Fm_top_a": 0.01, "Fm_bottom_a": 1.7782794100389228, "Fm_top_b": 0.01, "Fm_bottom_b": 0.01,
          "eta": 0.3, "theta": 0.4})
# held out from the rate term's fit: the other row, other levels, another pose
STEPS_CHECK = ({"Fm_top_a": 0.05623413251903491, "Fm_bottom_a": 0.31622776601683794, "Fm_top_b": 10.0,
                "Fm_bottom_b": 0.31622776601683794, "eta": -0.2, "theta": -0.6},
               {"Fm_top_a": 10.0, "Fm_bottom_a": 0.31622776601683794, "Fm_top_b": 0.05623413251903491,
                "Fm_bottom_b": 0.31622776601683794, "eta": -0.2, "theta": -0.6})
STEP_BEATS = 8
# held-out switching sequences (fsi in the loop): seeds and poses; 6 switches held 2 beats each
SEQUENCES = ({"seed": 11, "eta": 0.25, "theta": 0.3}, {"seed": 12, "eta": -0.4, "theta": 1.0},
             {"seed": 13, "eta": 0.7, "theta": -0.5})
SEQ_FIXED = dict(seq_start=(0.05623413251903491, 0.31622776601683794), seq_switches=6, seq_hold=2)
KINDS = ("row", "pair", "hybrid")


def _levels(x):
    """A check pair's value as the exact level (ENV_FM_LEVELS or FM_NODES)."""
    for v in (*CS.ENV_FM_LEVELS, *CS.FM_NODES):
        if math.isclose(x, v, rel_tol=1e-5):
            return v
    return x


def report(spec: dict) -> None:
    """Print the model's fit, held-out table, hidden-state check and build
    cost from a model file's contents (what docs/channel_stiffness.md shows)."""
    best = spec["default_kind"]
    print(f"default kind: {best}")
    for k, v in spec["comparison"].items():
        for reg in ("inner", "outer"):
            s_ = v[reg]
            if s_["count"]:
                print(f"  {k:4s} {reg} ({s_['count']} points): max err_U {s_['max_err_U']:.3f} (|eta|<=0.5 scale "
                      f"{s_['max_err_U_b']:.3f}), max err_Omega {s_['max_err_Omega']:.3f} ({s_['max_err_Omega_b']:.3f}), "
                      f"rms {s_['rms_err_U']:.3f} / {s_['rms_err_Omega']:.3f}, max err_P {s_['max_err_P']:.3f}, max |dV| "
                      f"{s_['max_abs_err_V']:.2e}; equivalent row alone {s_['max_err_U_row']:.3f} / "
                      f"{s_['max_err_Omega_row']:.3f}, map interpolation alone {s_['max_err_U_interp']:.3f} / "
                      f"{s_['max_err_Omega_interp']:.3f}")
        for c in v["free_checks"]:
            print(f"    free space ({c['Fm_top']:.4g}, {c['Fm_bottom']:.4g}): U {c['U_fsi']:+.5f} vs {c['U_model']:+.5f} "
                  f"({c['err_U']:.3f}), Omega {c['Omega_fsi']:+.5f} vs {c['Omega_model']:+.5f} ({c['err_Omega']:.3f}), "
                  f"P {c['P_fsi']:.4f} vs {c['P_model']:.4f} ({c['err_P']:.3f})")
    print("pair fit nodes (free space): (Fm_top, Fm_bottom) -> (H_top, H_bottom) [λ], rho, residuals / scales")
    for n in spec["fits"]["pair"]["nodes"]:
        print(f"  ({n['Fm_top']:.4g}, {n['Fm_bottom']:.4g}) -> ({n['H_top']:.4f}, {n['H_bottom']:.4f}), rho "
              f"{n['rho']:+.4f}, dU {n['err_U']:.4f}, dOmega {n['err_Omega']:.4f}")
    print("row fit (free space, upper row Fm = 0.01): H_eff(Fm) [λ], rho, residuals / scales")
    for n in spec["fits"]["row"]["nodes"]:
        print(f"  Fm = {n['Fm']:8.4g}: H_eff = {n['H_eff']:.5f}, rho = {n['rho']:+.4f}; dU {n['err_U']:.4f}, "
              f"dOmega {n['err_Omega']:.4f}")
    errors = spec["held_out"]
    sc, sb = errors["scales"], errors["scales_inner"]
    print(f"held out (channel W = 2, kind {best}): max|Omega_model| = {sc['max_abs_Omega']:.5f} rad/T, U range = "
          f"{sc['U_range']:.5f} λ/T ({sc['U_min']:+.5f} … {sc['U_max']:+.5f}); over |eta| <= 0.5: "
          f"{sb['max_abs_Omega']:.5f}, {sb['U_range']:.5f}")
    print(f"{'Fm_top':>7} {'Fm_bot':>7} {'eta':>7} {'theta':>7} {'U_fsi':>9} {'U_mod':>9} {'Om_fsi':>9} {'Om_mod':>9} "
          f"{'eU':>6} {'eOm':>6} {'eU_b':>6} {'eOm_b':>6} {'eU_row':>6} {'eOm_row':>7} {'eP':>6} {'beats':>5} {'wall':>5}")
    for r in errors["per_point"]:
        p = r["point"]
        print(f"{p['Fm_top']:7.4g} {p['Fm_bottom']:7.4g} {p['eta']:+7.3f} {p['theta']:+7.3f} {r['U_fsi']:+9.5f} "
              f"{r['U_model']:+9.5f} {r['Omega_fsi']:+9.5f} {r['Omega_model']:+9.5f} {r['err_U']:6.3f} "
              f"{r['err_Omega']:6.3f} {r['err_U_b']:6.3f} {r['err_Omega_b']:6.3f} {r['err_U_row']:6.3f} "
              f"{r['err_Omega_row']:7.3f} {r['err_P']:6.3f} {r['beats']:5d} {r['wall_s']:5.0f}")
    for h in spec["hidden_state"]["steps"]:
        p = h["point"]
        print(f"step ({p['Fm_top_a']:.4g}, {p['Fm_bottom_a']:.4g}) -> ({p['Fm_top_b']:.4g}, {p['Fm_bottom_b']:.4g}) at "
              f"(eta, theta) = ({p['eta']}, {p['theta']}), {h['role']}: rms err U / Omega (beat 1 Omega): "
              + "; ".join(f"{m} {h[m + '_rms_err_U']:.4f} / {h[m + '_rms_err_Omega']:.4f} ({h[m + '_beat1_err_Omega']:.4f})"
                          for m in ("quasi_static", "effective", "rate"))
              + f"; the FSI's own settled gait b {h['settled_b_rms_err_U']:.4f} / {h['settled_b_rms_err_Omega']:.4f}")
        print(f"  {'beat':>4} {'U_fsi':>9} {'U_qs':>9} {'U_rate':>9} {'Om_fsi':>9} {'Om_qs':>9} {'Om_eff':>9} {'Om_rate':>9}")
        for i in range(len(h["fsi"]["U"])):
            print(f"  {i + 1:4d} {h['fsi']['U'][i]:+9.5f} {h['quasi_static']['U'][i]:+9.5f} "
                  f"{h['rate']['U'][i]:+9.5f} {h['fsi']['Omega'][i]:+9.5f} {h['quasi_static']['Omega'][i]:+9.5f} "
                  f"{h['effective']['Omega'][i]:+9.5f} {h['rate']['Omega'][i]:+9.5f}")
        print(f"  settled a: U {h['settled_a']['U']:+.5f}, Omega {h['settled_a']['Omega']:+.5f}; settled b: U "
              f"{h['settled_b']['U']:+.5f}, Omega {h['settled_b']['Omega']:+.5f}")
    for q in spec["hidden_state"].get("sequences", []):
        p = q["point"]
        print(f"sequence seed {p['seed']:.0f} at (eta, theta) = ({p['eta']}, {p['theta']}), schedule {q['schedule']}: "
              "rms err U / Omega (max err Omega): " + "; ".join(
                  f"{m} {q[m + '_rms_err_U']:.4f} / {q[m + '_rms_err_Omega']:.4f} ({q[m + '_max_err_Omega']:.4f})"
                  for m in ("quasi_static", "effective", "rate")))
    hp = spec["hidden_state"].get("params")
    if hp:
        print("rate terms (upper row; fitted on the calibration steps): " + ", ".join(
            f"{d}: tau {hp['tau'][d]:.3f} T, k_U {hp['k_U'][d]:+.2e} λ, k_V {hp['k_V'][d]:+.2e} λ, k_Omega "
            f"{hp['k_Omega'][d]:+.2e} rad" for d in ("softening", "stiffening")))
    pv = spec["provenance"]
    print(f"build: {pv['build_command']} at {pv['git_commit'][:12]}; wall {pv['build_wall_s']} s on "
          f"{pv['workers']} workers; stages {pv['stage_stats']}; solver wall summed {pv['solver_wall_s_total']}; "
          f"median per task {pv['median_gait_wall_s']}")


def _g(x, d=4):
    return f"{x:.{d}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"


def markdown(spec: dict) -> None:
    """The docs' tables (docs/channel_stiffness.md) from a model file."""
    e = spec["held_out"]
    print("held-out table:")
    for r in e["per_point"]:
        p = r["point"]
        print(f"| {_g(p['Fm_top'], 3)} | {_g(p['Fm_bottom'], 3)} | {p['eta']:+.3f} | {p['theta']:+.3f} | "
              f"{r['U_fsi']:+.5f} | {r['U_model']:+.5f} | {r['Omega_fsi']:+.5f} | {r['Omega_model']:+.5f} | "
              f"{100 * r['err_U']:.1f} % | {100 * r['err_Omega']:.1f} % | {100 * r['err_U_b']:.1f} % | "
              f"{100 * r['err_Omega_b']:.1f} % | {100 * r['err_U_row']:.1f}, {100 * r['err_Omega_row']:.1f} % | "
              f"{100 * r['err_P']:.1f} % |")
    print("\nsummary:")
    for k, v in spec["comparison"].items():
        for reg, name in (("inner", "\\|η\\| ≤ 0.5"), ("outer", "0.5 < \\|η\\| ≤ 0.9")):
            s_ = v[reg]
            star = "**" if k == spec["default_kind"] else ""
            print(f"| {star}{k}{star} | {name} ({s_['count']}) | {100 * s_['max_err_U']:.1f} % ({100 * s_['rms_err_U']:.1f}) | "
                  f"{100 * s_['max_err_Omega']:.1f} % ({100 * s_['rms_err_Omega']:.1f}) | "
                  f"{100 * s_['max_err_U_b']:.1f} % | {100 * s_['max_err_Omega_b']:.1f} % | "
                  f"{100 * s_['max_err_P']:.1f} % | {s_['max_abs_err_V']:.1e} | "
                  f"{100 * s_['max_err_U_row']:.1f}, {100 * s_['max_err_Omega_row']:.1f} % | "
                  f"{100 * s_['max_err_U_interp']:.1f}, {100 * s_['max_err_Omega_interp']:.1f} % |")
    print("\nhidden state:")
    print("| step (Fm_top, Fm_bottom) | (η, θ) | role | quasi-static: RMS ε_U, ε_Ω | effective Fm | rate term | "
          "beat-1 ε_Ω: quasi-static / rate |")
    print("|---|---|---|---|---|---|---|")
    for h in spec["hidden_state"]["steps"]:
        p = h["point"]
        print(f"| ({_g(p['Fm_top_a'], 3)}, {_g(p['Fm_bottom_a'], 3)}) → ({_g(p['Fm_top_b'], 3)}, "
              f"{_g(p['Fm_bottom_b'], 3)}) | ({p['eta']}, {p['theta']}) | {h['role']} | "
              + " | ".join(f"{100 * h[m + '_rms_err_U']:.1f}, {100 * h[m + '_rms_err_Omega']:.1f} %"
                           for m in ("quasi_static", "effective", "rate"))
              + f" | {100 * h['quasi_static_beat1_err_Omega']:.1f} / {100 * h['rate_beat1_err_Omega']:.1f} % |")
    print("\nsequences:")
    print("| seed | (η, θ) | quasi-static: RMS ε_U, ε_Ω (max ε_Ω) | effective Fm | rate term |")
    print("|---|---|---|---|---|")
    for q in spec["hidden_state"].get("sequences", []):
        p = q["point"]
        print(f"| {p['seed']:.0f} | ({p['eta']}, {p['theta']}) | " + " | ".join(
            f"{100 * q[m + '_rms_err_U']:.1f}, {100 * q[m + '_rms_err_Omega']:.1f} % ({100 * q[m + '_max_err_Omega']:.1f} %)"
            for m in ("quasi_static", "effective", "rate")) + " |")
    pv = spec["provenance"]
    print("\nbuild:")
    print("| stage | tasks | solver time summed [s] | median task [s] |")
    print("|---|---|---|---|")
    for k in ("free", "heldout", "steps", "sequences", "rigid"):
        n = sum(pv["stage_stats"][k][x] for x in ("reused", "computed")) if k in pv["stage_stats"] else 0
        print(f"| {k} | {n} | {pv['solver_wall_s_total'].get(k, 0):.0f} | {pv['median_gait_wall_s'].get(k, 0):.1f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dask", default=None, help="scheduler address (default: a LocalCluster)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers (one thread each)")
    ap.add_argument("--inner", type=int, default=16)
    ap.add_argument("--outer", type=int, default=8)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--store-dir", default="runs/channel_stiffness")
    ap.add_argument("--out", default=str(CS.DEFAULT_MODEL))
    ap.add_argument("--no-steps", action="store_true", help="skip the step responses")
    ap.add_argument("--report", action="store_true", help="print the tables of the model at --out; solve nothing")
    ap.add_argument("--markdown", action="store_true", help="with --report: the docs' markdown tables")
    args = ap.parse_args(argv)
    if args.report:
        with open(args.out) as fh:
            spec = json.load(fh)
        (markdown if args.markdown else report)(spec)
        return 0
    command = "python scripts/build_channel_stiffness.py" + "".join(f" {a}" for a in (argv or sys.argv[1:]))
    commit, clean = _build.git_commit(), _build.package_tree_clean()
    t_all = time.perf_counter()

    cluster = None
    if args.dask:
        from dask.distributed import Client
        client = Client(args.dask)
    else:
        from dask.distributed import Client, LocalCluster
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    sd = args.store_dir
    stats = {}
    try:
        free_pts = [{"Fm_top": CS.FM_STIFF, "Fm_bottom": F} for F in CS.FM_NODES]
        free_pts += [{"Fm_top": _levels(a), "Fm_bottom": _levels(b)} for a, b in FREE_CHECKS]
        F = CS.PAIR_NODES
        free_pts += [{"Fm_top": F[i], "Fm_bottom": F[j]} for i in range(len(F)) for j in range(i, len(F))]
        free, stats["free"] = CS.solve_stage(free_pts, CS.FREE_FIXED, axes=CS.FREE_AXES,
                                             store_format=CS.FREE_STORE_FORMAT, client=client,
                                             store=f"{sd}/free.jsonl", desc="free-space gaits")
        held_pts = CS.held_out_points(args.inner, args.outer, args.seed)
        held, stats["heldout"] = CS.solve_stage(held_pts, CS.CHANNEL_FIXED, axes=CS.GAIT_AXES,
                                                store_format=CS.GAIT_STORE_FORMAT, client=client,
                                                store=f"{sd}/heldout.jsonl", desc="channel gaits")
        steps = {}
        if not args.no_steps:
            sfix = dict(CS.CHANNEL_FIXED, step_beats=STEP_BEATS)
            steps, stats["steps"] = CS.solve_stage(STEPS + STEPS_CHECK, sfix, axes=CS.STEP_AXES, solve=CS.solve_step,
                                                   store_format=CS.STEP_STORE_FORMAT, client=client,
                                                   store=f"{sd}/steps.jsonl", desc="step responses")
        seqs = {}
        if not args.no_steps:
            seqs, stats["sequences"] = CS.solve_stage(SEQUENCES, dict(CS.CHANNEL_FIXED, **SEQ_FIXED), axes=CS.SEQ_AXES,
                                                      solve=CS.solve_sequence, store_format=CS.SEQ_STORE_FORMAT,
                                                      client=client, store=f"{sd}/sequences.jsonl",
                                                      desc="switching sequences")
        line = {r["point"]["Fm_bottom"]: r for r in free.values() if r["point"]["Fm_top"] == CS.FM_STIFF
                and any(math.isclose(r["point"]["Fm_bottom"], F, rel_tol=1e-9) for F in CS.FM_NODES)}
        fr = load_free_rows()
        fit_row = CS.fit_equivalent_rows(line, fr)
        grid = {(r["point"]["Fm_top"], r["point"]["Fm_bottom"]): r for r in free.values()}
        fit_pair = CS.fit_equivalent_pairs(grid, fr, U_scale=fit_row["U_scale"], Omega_scale=fit_row["Omega_scale"])
        rmap = load_rows()
        fixed = {k: CS.CHANNEL_FIXED[k] for k in ("A", "L", "H", "Nm", "mode", "W", "steps_per_cycle")}
        spec = {"format": CS.MODEL_FORMAT, "fixed": fixed,
                "fits": {"row": fit_row, "pair": fit_pair, "hybrid": CS.hybrid_fit(fit_row, fit_pair)}}
        # the rigid solver at every held-out point's equivalent pair, for both kinds (the split of the error)
        rpts = [CS.rigid_point(CS.ChannelStiffnessModel(spec, rmap, kind=k), r["point"]) for k in KINDS
                for r in held.values()]
        rigid, stats["rigid"] = CS.solve_stage(rpts, dict(rmap.fixed), axes=ETA_AXES, solve=solve_point,
                                               store_format=CS.RIGID_STORE_FORMAT, client=client,
                                               store=f"{sd}/rigid.jsonl", desc="rigid solves")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    results = {}
    for kind in KINDS:
        model = CS.ChannelStiffnessModel(spec, rmap, kind=kind)
        # two elastic rows in free space against free_rows at the model's rigid pair
        checks = []
        for a, b in FREE_CHECKS:
            a, b = _levels(a), _levels(b)
            r = free[_build.point_key({"Fm_top": a, "Fm_bottom": b}, CS.FREE_AXES)]
            ht, hb, ex = (float(v) for v in model.heights(a, b))
            c = {f: float(fr.interpolate(f, H_top=ht, H_bottom=hb).mean()) for f in ("U_t", "Omega_t", "power_t")}
            P = c["power_t"] * (1 + ex)
            checks.append({"Fm_top": a, "Fm_bottom": b, "U_fsi": r["U"], "Omega_fsi": r["Omega"], "P_fsi": r["power"],
                           "U_model": c["U_t"], "Omega_model": c["Omega_t"], "P_model": P,
                           "err_U": abs(c["U_t"] - r["U"]) / fit_row["U_scale"],
                           "err_Omega": abs(c["Omega_t"] - r["Omega"]) / fit_row["Omega_scale"],
                           "err_P": abs(P - r["power"]) / r["power"]})
        errors = CS.held_out_errors(model, list(held.values()), rigid=rigid)
        hidden = []
        sc = errors["scales"]
        calib_keys = {_build.point_key(q, CS.STEP_AXES) for q in STEPS}
        calib = [r for k_, r in steps.items() if k_ in calib_keys]
        rate = CS.fit_rate_terms(calib, sc["U_range"], sc["max_abs_Omega"]) if calib else None

        def rms(x, y, s):
            return float(np.sqrt(np.mean((np.asarray(x) - np.asarray(y)) ** 2)) / s)

        for key_, r in steps.items():
            p = r["point"]
            a, b = (p["Fm_top_a"], p["Fm_bottom_a"]), (p["Fm_top_b"], p["Fm_bottom_b"])
            n = len(r["beat"]["U"])
            row = {"point": p, "role": "calibration" if key_ in calib_keys else "check", "fsi": r["beat"],
                   "settled_a": r["settled_a"], "settled_b": r["settled_b"]}
            for mode in ("quasi_static", "effective", "rate"):
                m = CS.RowHairState(model, rate, mode=mode).beats(a, b, p["eta"], p["theta"], n)
                row[mode] = m
                row[mode + "_rms_err_U"] = rms(m["U"], r["beat"]["U"], sc["U_range"])
                row[mode + "_rms_err_Omega"] = rms(m["Omega"], r["beat"]["Omega"], sc["max_abs_Omega"])
                row[mode + "_beat1_err_Omega"] = abs(m["Omega"][0] - r["beat"]["Omega"][0]) / sc["max_abs_Omega"]
            # the FSI's own settled gait b held from the switch on: the transient's share of the error
            row["settled_b_rms_err_U"] = rms([r["settled_b"]["U"]] * n, r["beat"]["U"], sc["U_range"])
            row["settled_b_rms_err_Omega"] = rms([r["settled_b"]["Omega"]] * n, r["beat"]["Omega"], sc["max_abs_Omega"])
            hidden.append(row)
        hidden.sort(key=lambda h: (h["role"] != "calibration", str(h["point"])))
        sequences = []
        for r in seqs.values():
            p = r["point"]
            row = {"point": p, "schedule": r["schedule"], "fsi": r["beat"]}
            for mode in ("quasi_static", "effective", "rate"):
                m = CS.RowHairState(model, rate, mode=mode).sequence(tuple(SEQ_FIXED["seq_start"]), r["schedule"],
                                                                     SEQ_FIXED["seq_hold"], p["eta"], p["theta"])
                row[mode] = m
                row[mode + "_rms_err_U"] = rms(m["U"], r["beat"]["U"], sc["U_range"])
                row[mode + "_rms_err_Omega"] = rms(m["Omega"], r["beat"]["Omega"], sc["max_abs_Omega"])
                row[mode + "_max_err_Omega"] = float(np.max(np.abs(np.asarray(m["Omega"]) - r["beat"]["Omega"]))
                                                     / sc["max_abs_Omega"])
            sequences.append(row)
        results[kind] = {"free_checks": checks, "held_out": errors, "hidden_state": hidden, "rate": rate,
                         "sequences": sequences}

    def worst(kind):
        s = results[kind]["held_out"]["inner"]
        return max(s["max_err_U"], s["max_err_Omega"])

    best = min(results, key=worst)
    spec["default_kind"] = best
    spec["fit"] = spec["fits"][best]
    spec["comparison"] = {k: {"inner": v["held_out"]["inner"], "outer": v["held_out"]["outer"],
                              "free_checks": v["free_checks"]} for k, v in results.items()}
    spec["free_checks"] = results[best]["free_checks"]
    spec["held_out"] = results[best]["held_out"]
    spec["hidden_state"] = {"model": "RowHairState: per row, phi relaxing toward ln Fm* at tau_d, velocities = the "
                                     "steady model at the materials' Fm* + k_d dphi/dt per row (the lower row "
                                     "mirrored), mode='rate'; mode='quasi_static' (the default) holds phi = ln Fm*",
                            "default_mode": "quasi_static", "params": results[best]["rate"],
                            "sequences": results[best]["sequences"],
                            "sequence_rule": dict(SEQ_FIXED, levels=list(CS.ENV_FM_LEVELS),
                                                  schedule="switching_schedule(seed, seq_switches)"),
                            "steps": results[best]["hidden_state"]}
    walls = {k: [r["wall_s"] for r in v.values()] for k, v in (("free", free), ("heldout", held), ("steps", steps),
                                                              ("sequences", seqs), ("rigid", rigid))}
    spec["provenance"] = {
        "source_solver": "flagenv.physics.fsi.FlexibleFSI (periodic gait, cycle()); rigid rows: "
                         "flagenv.physics.channel.ChannelBEM via the rows_eta channel map",
        "frame": "body", "rigid_map": os.path.relpath(str(ROWS_MAP), os.getcwd()),
        "free_rows": os.path.relpath(str(FREE_ROWS_MAP), os.getcwd()),
        "rigid_map_commit": rmap.provenance.get("git_commit"),
        "resolution": {"n_per_wavelength": 64, "n_per_hair": 4, "steps_per_cycle": CS.STEPS_PER_CYCLE,
                       "note": "FSI: the package defaults for the environments' swimmer"},
        "units": {"U": "λ/T", "V": "λ/T", "Omega": "rad/T", "P": "μλ²/T²", "H_eff": "λ", "rho": "1",
                  "eta": "1 (y0 = eta · y_max(theta))", "theta": "rad", "Fm": "1"},
        "held_out_seed": args.seed, "package_version": flagenv.__version__, "git_commit": commit,
        "package_tree_clean": clean, "build_command": command,
        "built_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "build_wall_s": round(time.perf_counter() - t_all, 1),
        "workers": 0 if args.dask else args.workers,
        "stage_stats": {k: {kk: (round(vv, 1) if isinstance(vv, float) else vv) for kk, vv in v.items()}
                        for k, v in stats.items()},
        "solver_wall_s_total": {k: round(float(np.sum(v)), 1) for k, v in walls.items()},
        "median_gait_wall_s": {k: round(float(np.median(v)), 1) for k, v in walls.items() if v},
    }
    with open(args.out, "w") as fh:
        json.dump(spec, fh, indent=1)
    report(spec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
