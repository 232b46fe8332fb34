"""The environments' swimmer between the channel walls with rows of
different rigidity: (U, V, Ω, P) over (Fm_top, Fm_bottom, η, θ) at the
fixed hair height, as an *equivalent rigid row* read off the rigid channel
map.

The model
---------
The swimmer is the environments' (A* = 0.05, L* = 1, Nm = 16, H* = 1/8 on
both rows, free mode) in their channel (W = 2 λ); each row's hairs have
their own flexibility number Fm (paper "Dimensional analysis": Fm = μ k A ω
H³ / EI; Fm → 0 is rigid).  An elastic row swims, to the error measured
below, as a *rigid* row of a lower height:

    (U, V, Ω)(Fm_top, Fm_bottom, η, θ) = map(H_top(Fm_top, Fm_bottom), H_bottom(Fm_top, Fm_bottom), η, θ)
    P = P_map(H_top, H_bottom, η, θ) · (1 + ρ(Fm_top, Fm_bottom))

with ``map`` the rigid channel map over (H_top, H_bottom, η, θ)
(``channel_map.load_rows``, ``ChannelBEM``, rigid hairs, layout
``rows_eta``: η = y0 / y_max(θ)).  The equivalent heights and the power
excess ρ are fitted in *free space* only, on FSI periodic gaits against
the rigid free-space table ``free_rows.json`` (``RigidBEM``): at each node
the rigid pair that best matches the FSI's cycle-mean U and Ω together.
Three kinds of fit (``ChannelStiffnessModel(kind=...)``):

* ``"row"`` (``fit_equivalent_rows``): one height per row, H_eff(Fm), from
  a line of gaits with the upper row stiff (Fm = 0.01) and the lower one
  on the quarter decades 0.01 … 10, linear in ln Fm; ρ a sum over rows;
* ``"pair"`` (``fit_equivalent_pairs``): both heights at once on the
  7 × 7 half decades of (Fm_top, Fm_bottom), bilinear in the logarithms;
* ``"hybrid"`` (``hybrid_fit``, the shipped default): ``"row"`` plus the
  pair fit's correction, bilinear between the pair nodes (exact at them).

No channel gait enters any fit: the walls come in through the rigid map
alone, and the held-out table (``held_out_errors``,
``data/channel_stiffness.json``, docs/channel_stiffness.md) measures the
whole model against ``FlexibleFSI`` periodic gaits in the channel.

Frames and units: U along the body's axis (+x the wave's direction), V
across it (+y the upper row's side), both body frame [λ/T]
(``bem.VELOCITY_FRAME``); Ω [rad/T] counter-clockwise; P [μλ²/T²]; η
dimensionless (y0 [λ] = η · y_max(θ)); θ [rad], the body's angle to the
channel axis.  A pose pointing backwards is the same swimmer rotated by π,
(y0, θ) ≡ (−y0, θ − π), so any θ is folded into [−π/2, π/2] first.

The hidden hair state
---------------------
``RowHairState`` carries one hidden state per row, φ [ln Fm], relaxing
toward the row's material ln Fm, and (``mode="rate"``) adds to the steady
model a term in each row's rate dφ/dt (the form of the 1-D ``transient``
model, per row, with the mirror relating the rows), its τ and k calibrated
on two channel FSI step responses (``fit_rate_terms``) and checked on two
others, where it does worse than the quasi-static model (φ = ln Fm at
once, the default mode); ``data/channel_stiffness.json`` records all
three modes against the four step responses.

Builder
-------
``scripts/build_channel_stiffness.py`` solves the free-space fit line, the
held-out channel gaits and the step responses as Dask tasks
(``solve_gait``, ``solve_step``; a ``LocalCluster`` by default, a scheduler
address with ``--dask``), each stage with its own resumable JSON-lines
store (``_build.solve_points``), and writes the model with its provenance.

Importable without gymnasium (and without dask until a build runs).
"""
from __future__ import annotations

import bisect
import math
import time
from pathlib import Path

import numpy as np

from .surrogate import DATA_DIR, OutOfGridError

DEFAULT_MODEL = DATA_DIR / "channel_stiffness.json"
MODEL_FORMAT = "flagenv-channel-stiffness/1"
BUILD_COMMAND = "python scripts/build_channel_stiffness.py"

# the environments' swimmer (flagenv.envs.pose, steer_model: A* = 0.05, L* = 1, Nm = 16, H* = 1/8 both
# rows, free mode) at the FSI's default mesh (64 elements per λ, 4 per hair), 64 FSI steps per beat
ENV_SWIMMER = dict(A=0.05, L=1.0, H=0.125, Nm=16, mode="free")
CHANNEL_W = 2.0  # [λ] the environments' channel (flagenv.envs.pose: channel_width)
STEPS_PER_CYCLE = 64
# y_max(θ) of the rigid rows_eta map (channel_map.ETA_FIXED): r_c = A + H_max, gap to the walls [λ]
ETA_GEOMETRY = dict(contact_radius=0.175, gap=0.05)
FREE_FIXED = dict(ENV_SWIMMER, domain="finite", steps_per_cycle=STEPS_PER_CYCLE)
CHANNEL_FIXED = dict(ENV_SWIMMER, domain="channel", W=CHANNEL_W, steps_per_cycle=STEPS_PER_CYCLE, **ETA_GEOMETRY)
# H_eff nodes: quarter decades over the environments' stiffness range 0.01 … 10 (its five levels,
# step_response.ENV_FM_LEVELS, are every third node)
FM_NODES = tuple(float(10.0 ** (-2.0 + 0.25 * k)) for k in range(13))
FM_STIFF = 0.01  # the fit line's upper row
# the pair fit's grid: half decades 0.01 … 10 (three of the five levels are nodes, 0.0562 and 1.78 fall
# between, so the held-out table also measures the interpolation in Fm)
PAIR_NODES = tuple(float(10.0 ** (-2.0 + 0.5 * k)) for k in range(7))
ENV_FM_LEVELS = tuple(float(10.0 ** e) for e in np.linspace(-2.0, 1.0, 5))

FREE_AXES = ("Fm_top", "Fm_bottom")
GAIT_AXES = ("Fm_top", "Fm_bottom", "eta", "theta")
STEP_AXES = ("Fm_top_a", "Fm_bottom_a", "Fm_top_b", "Fm_bottom_b", "eta", "theta")
FREE_STORE_FORMAT = "flagenv-channel-stiffness-free-points/1"
GAIT_STORE_FORMAT = "flagenv-channel-stiffness-gait-points/1"
STEP_STORE_FORMAT = "flagenv-channel-stiffness-step-points/1"
RIGID_STORE_FORMAT = "flagenv-channel-stiffness-rigid-points/1"


# --------------------------------------------------------------------------
# the source: FSI periodic gaits and step responses (Dask tasks)
# --------------------------------------------------------------------------


def _y0(fixed: dict, eta: float, theta: float) -> float:
    from .channel_map import y_max

    return float(eta) * float(y_max(fixed, float(theta)))


def gait_params(fixed: dict, point: dict):
    """``SwimmerParams`` of a gait point: free space (``fixed["domain"] ==
    "finite"``) or the channel at y0 = η · y_max(θ), θ."""
    from ..physics.params import SwimmerParams

    kw = {k: fixed[k] for k in ("A", "L", "H", "Nm", "mode")}
    if fixed["domain"] == "channel":
        kw.update(domain="channel", W=float(fixed["W"]), theta=float(point["theta"]),
                  y0=_y0(fixed, point["eta"], point["theta"]))
    return SwimmerParams(**kw)


def _threads_one():
    import os

    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(v, "1")


def solve_gait(fixed: dict, point: dict) -> dict:
    """The FSI periodic gait (``FlexibleFSI.cycle``) at a point over
    ``FREE_AXES`` or ``GAIT_AXES``: cycle means U, V [λ/T, body frame],
    Ω [rad/T], power [μλ²/T²] (and U_lab, V_lab in the channel), the
    per-step record of the reported beat and the solve's convergence record.
    A plain picklable function of plain data, for Dask workers.  Refuses a
    gait that did not converge."""
    _threads_one()
    from ..physics.fsi import FlexibleFSI

    t0 = time.perf_counter()
    p = gait_params(fixed, point)
    f = FlexibleFSI(p, float(point["Fm_top"]), int(fixed["steps_per_cycle"]), Fm_bottom=float(point["Fm_bottom"]))
    r = f.cycle()
    if not r.converged:
        raise RuntimeError(f"FSI gait at {point} did not converge (state residual {r.state_residual:.2e})")
    out = {"point": {k: float(v) for k, v in point.items()}, "U": float(r.U), "V": float(r.V),
           "Omega": float(r.Omega), "power": float(r.power),
           "U_t": np.asarray(r.U_t, float).tolist(), "V_t": np.asarray(r.V_t, float).tolist(),
           "Omega_t": np.asarray(r.Omega_t, float).tolist(), "power_t": np.asarray(r.power_t, float).tolist(),
           "beats": int(r.cycles), "state_residual": float(r.state_residual),
           "leading_eigenvalue": float(r.leading_eigenvalue), "y0": float(p.y0), "method": str(r.method),
           "operator": str(getattr(f.bem, "method", "free")), "wall_s": time.perf_counter() - t0}
    if fixed["domain"] == "channel":
        out["U_lab"], out["V_lab"] = float(r.U_lab), float(r.V_lab)
    return out


def solve_step(fixed: dict, point: dict) -> dict:
    """A step response in the channel: the periodic gait at rows a
    (``Fm_top_a``, ``Fm_bottom_a``), the rigidity switched to rows b at beat
    phase 0, then ``fixed["step_beats"]`` beats; per-beat means U, V [λ/T,
    body frame], Ω [rad/T], power [μλ²/T²], and the settled gait at b."""
    _threads_one()
    from ..physics.fsi import FlexibleFSI

    t0 = time.perf_counter()
    p = gait_params(fixed, point)
    S = int(fixed["steps_per_cycle"])
    a = FlexibleFSI(p, float(point["Fm_top_a"]), S, Fm_bottom=float(point["Fm_bottom_a"]))
    ra = a.cycle()
    b = FlexibleFSI(p, float(point["Fm_top_b"]), S, Fm_bottom=float(point["Fm_bottom_b"]))
    rb = b.cycle()
    if not (ra.converged and rb.converged):
        raise RuntimeError(f"step {point}: a settled gait did not converge")
    a.set_state(ra.state)
    a.set_Fm(float(point["Fm_top_b"]), float(point["Fm_bottom_b"]))
    rec = {k: [] for k in ("U", "V", "Omega", "power")}
    for _ in range(int(fixed["step_beats"])):
        beat = a.advance(1.0)
        for k in rec:
            rec[k].append(float(getattr(beat, k)))
    return {"point": {k: float(v) for k, v in point.items()}, "beat": rec,
            "settled_a": {k: float(getattr(ra, k)) for k in ("U", "V", "Omega", "power")},
            "settled_b": {k: float(getattr(rb, k)) for k in ("U", "V", "Omega", "power")},
            "beats_a": int(ra.cycles), "beats_b": int(rb.cycles), "y0": float(p.y0),
            "wall_s": time.perf_counter() - t0}


SEQ_AXES = ("seed", "eta", "theta")
SEQ_STORE_FORMAT = "flagenv-channel-stiffness-sequence-points/1"


def switching_schedule(seed: int, n_switches: int, levels=ENV_FM_LEVELS) -> list:
    """A random switching sequence: ``n_switches`` (Fm_top, Fm_bottom)
    pairs, each row's Fm drawn from ``levels`` at every switch (a row may
    keep its level), by ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(int(seed))
    return [(float(levels[rng.integers(len(levels))]), float(levels[rng.integers(len(levels))]))
            for _ in range(n_switches)]


def solve_sequence(fixed: dict, point: dict) -> dict:
    """``FlexibleFSI`` in the loop on a switching sequence at a fixed pose:
    from the settled gait at ``fixed["seq_start"]`` = (Fm_top, Fm_bottom),
    the rows switched at beat phase 0 every ``fixed["seq_hold"]`` beats to
    ``switching_schedule(point["seed"], fixed["seq_switches"])``; per-beat
    means U, V [λ/T, body frame], Ω [rad/T], power [μλ²/T²]."""
    _threads_one()
    from ..physics.fsi import FlexibleFSI

    t0 = time.perf_counter()
    p = gait_params(fixed, point)
    S = int(fixed["steps_per_cycle"])
    a = [float(x) for x in fixed["seq_start"]]
    f = FlexibleFSI(p, a[0], S, Fm_bottom=a[1])
    ra = f.cycle()
    if not ra.converged:
        raise RuntimeError(f"sequence {point}: the start gait did not converge")
    f.set_state(ra.state)
    sched = switching_schedule(point["seed"], int(fixed["seq_switches"]))
    rec = {k: [] for k in ("U", "V", "Omega", "power")}
    for top, bottom in sched:
        f.set_Fm(top, bottom)
        for _ in range(int(fixed["seq_hold"])):
            beat = f.advance(1.0)
            for k in rec:
                rec[k].append(float(getattr(beat, k)))
    return {"point": {k: float(v) for k, v in point.items()}, "schedule": sched, "beat": rec,
            "settled_start": {k: float(getattr(ra, k)) for k in ("U", "V", "Omega", "power")},
            "y0": float(p.y0), "wall_s": time.perf_counter() - t0}


def synthetic_solve(fixed: dict, point: dict) -> dict:
    """A cheap stand-in for ``solve_gait`` (the fault test's): a fixed
    smooth function of the point after ``fixed["sleep_s"]`` of sleep, so a
    build can be interrupted mid-way at no solver cost."""
    time.sleep(float(fixed.get("sleep_s", 0.0)))
    x = np.array([float(point[k]) for k in sorted(point)])
    return {"point": {k: float(v) for k, v in point.items()}, "U": float(np.sin(x).sum()),
            "Omega": float(np.cos(1.7 * x).prod()), "wall_s": float(fixed.get("sleep_s", 0.0))}


def solve_stage(points, fixed: dict, *, axes, store_format: str, solve=solve_gait, client=None, store=None,
                progress: bool = True, desc: str = "FSI gaits", max_points: int | None = None):
    """Solve ``points`` with ``solve`` on Dask, resuming from ``store``
    (``_build.solve_points``: a LocalCluster when ``client`` is None, a
    scheduler address or a ``Client`` otherwise)."""
    from . import _build

    return _build.solve_points(list(points), fixed, solve, axes=axes, store_format=store_format, client=client,
                               store=store, progress=progress, desc=desc, max_points=max_points)


# --------------------------------------------------------------------------
# the fit: H_eff(Fm) and ρ(Fm) on the free-space line
# --------------------------------------------------------------------------


def fit_equivalent_rows(line: dict, free_rows, *, U_scale: float | None = None,
                        Omega_scale: float | None = None) -> dict:
    """H_eff and ρ at the Fm nodes from the free-space FSI line ``line``
    (Fm_bottom -> result of ``solve_gait`` at Fm_top = FM_STIFF) and the
    rigid free-space table ``free_rows`` (``channel_map.load_free_rows``).

    H_eff(FM_STIFF) is the equal-row height whose rigid U is the FSI's at
    (FM_STIFF, FM_STIFF); each other node's H_eff is the lower-row height
    that, with the upper row at H_eff(FM_STIFF), minimises
    (ΔU / U_scale)² + (ΔΩ / Ω_scale)² (scales: the rigid table's U range and
    largest |Ω| with one row at H, by default), on a 1/4096 λ grid.
    ρ(Fm) = P_FSI / P_rigid(H_eff) − 1 − ρ(FM_STIFF), with ρ(FM_STIFF) half
    the equal rows' excess.  Returns the nodes and every node's residual."""
    H_max = float(free_rows.axes["H_top"][-1])
    hs = np.linspace(0.0, H_max, 4097)

    def rigid(top, bottom):
        c = {f: free_rows.interpolate(f, H_top=np.broadcast_to(top, np.shape(bottom)), H_bottom=bottom).mean(axis=-1)
             for f in ("U_t", "Omega_t", "power_t")}
        return c["U_t"], c["Omega_t"], c["power_t"]

    U_eq = free_rows.interpolate("U_t", H_top=hs, H_bottom=hs).mean(axis=-1)
    s = line[FM_STIFF]
    h0 = float(hs[np.argmin(np.abs(U_eq - s["U"]))])
    U_h, W_h, P_h = rigid(h0, hs)
    U_scale = float(U_h.max() - U_h.min()) if U_scale is None else U_scale
    Omega_scale = float(np.abs(W_h).max()) if Omega_scale is None else Omega_scale
    P_eq = float(rigid(h0, np.array([h0]))[2][0])
    rho0 = 0.5 * (s["power"] / P_eq - 1.0)
    nodes = []
    for Fm in sorted(line):
        r = line[Fm]
        if Fm == FM_STIFF:
            h, i = h0, int(np.argmin(np.abs(hs - h0)))
        else:
            i = int(np.argmin(((U_h - r["U"]) / U_scale) ** 2 + ((W_h - r["Omega"]) / Omega_scale) ** 2))
            h = float(hs[i])
        rho = rho0 if Fm == FM_STIFF else r["power"] / float(P_h[i]) - 1.0 - rho0
        nodes.append({"Fm": float(Fm), "H_eff": h, "rho": float(rho), "U_fsi": r["U"], "Omega_fsi": r["Omega"],
                      "power_fsi": r["power"], "U_rigid": float(U_h[i]), "Omega_rigid": float(W_h[i]),
                      "err_U": float(abs(U_h[i] - r["U"]) / U_scale),
                      "err_Omega": float(abs(W_h[i] - r["Omega"]) / Omega_scale)})
    return {"kind": "row", "nodes": nodes, "H_top_of_line": h0, "U_scale": U_scale, "Omega_scale": Omega_scale,
            "rule": "H_eff: argmin over the lower row's rigid height of (dU/U_scale)^2 + (dOmega/Omega_scale)^2 "
                    "with the upper row at H_eff(0.01) (free_rows.json, RigidBEM); rho: P_fsi / P_rigid(H_eff) "
                    "- 1 - rho(0.01), rho(0.01) = half the equal stiff rows' excess"}


def fit_equivalent_pairs(grid: dict, free_rows, *, U_scale: float, Omega_scale: float, n: int = 513) -> dict:
    """Equivalent rigid heights of *both* rows at once: at each node
    (Fm_top, Fm_bottom) of ``PAIR_NODES`` (``grid``: (Fm_top, Fm_bottom) ->
    ``solve_gait`` result, Fm_top <= Fm_bottom; the rest is the mirror,
    rows swapped, Ω negated) the rigid pair (H_top, H_bottom) of
    ``free_rows`` that minimises (ΔU / U_scale)² + (ΔΩ / Ω_scale)² on an
    n × n grid (equal heights on the diagonal, where Ω = 0), and the pair's
    relative power excess ρ = P_FSI / P_rigid − 1.  Returns (len, len)
    arrays over (Fm_top, Fm_bottom) and every node's residual."""
    F = np.array(PAIR_NODES)
    k = F.size
    H_max = float(free_rows.axes["H_top"][-1])
    hs = np.linspace(0.0, H_max, n)
    HT, HB = np.meshgrid(hs, hs, indexing="ij")
    U2 = free_rows.interpolate("U_t", H_top=HT, H_bottom=HB).mean(axis=-1)
    W2 = free_rows.interpolate("Omega_t", H_top=HT, H_bottom=HB).mean(axis=-1)
    P2 = free_rows.interpolate("power_t", H_top=HT, H_bottom=HB).mean(axis=-1)
    Ht, Hb, rho = np.full((k, k), np.nan), np.full((k, k), np.nan), np.full((k, k), np.nan)
    nodes = []
    for i in range(k):
        for j in range(i, k):
            r = _lookup(grid, F[i], F[j])
            if i == j:
                d = np.abs(np.diag(U2) - r["U"])
                a = b = int(np.argmin(d))
            else:
                cost = ((U2 - r["U"]) / U_scale) ** 2 + ((W2 - r["Omega"]) / Omega_scale) ** 2
                a, b = np.unravel_index(int(np.argmin(cost)), cost.shape)
            Ht[i, j], Hb[i, j] = hs[a], hs[b]
            Ht[j, i], Hb[j, i] = hs[b], hs[a]
            rho[i, j] = rho[j, i] = r["power"] / float(P2[a, b]) - 1.0
            nodes.append({"Fm_top": float(F[i]), "Fm_bottom": float(F[j]), "H_top": float(hs[a]),
                          "H_bottom": float(hs[b]), "rho": float(rho[i, j]), "U_fsi": r["U"], "Omega_fsi": r["Omega"],
                          "err_U": float(abs(U2[a, b] - r["U"]) / U_scale),
                          "err_Omega": float(abs(W2[a, b] - r["Omega"]) / Omega_scale)})
    return {"kind": "pair", "Fm_nodes": F.tolist(), "H_top": Ht.tolist(), "H_bottom": Hb.tolist(),
            "rho": rho.tolist(), "nodes": nodes, "U_scale": U_scale, "Omega_scale": Omega_scale,
            "rule": f"(H_top, H_bottom): argmin of (dU/U_scale)^2 + (dOmega/Omega_scale)^2 on a {n} x {n} grid of "
                    "free_rows.json (RigidBEM), equal heights on the diagonal; rho = P_fsi / P_rigid - 1; "
                    "bilinear in (ln Fm_top, ln Fm_bottom)"}


def hybrid_fit(fit_row: dict, fit_pair: dict) -> dict:
    """The per-row heights (fine in Fm: ``FM_NODES``) plus the pair fit's
    correction on its coarser grid: H_top(Fm_top, Fm_bottom) =
    H_row(Fm_top) + ΔH_top(Fm_top, Fm_bottom), ΔH the pair fit's heights
    less the per-row ones at the pair nodes, bilinear in (ln Fm_top, ln
    Fm_bottom) between them; the power excess likewise.  At a pair node it
    is the pair fit; along Fm_top = 0.01 the row fit up to the pair fit's
    residual there."""
    lnR = np.log([n["Fm"] for n in fit_row["nodes"]])
    HR = np.array([n["H_eff"] for n in fit_row["nodes"]])
    RR = np.array([n["rho"] for n in fit_row["nodes"]])
    F = np.log(np.array(fit_pair["Fm_nodes"]))
    hr, rr = np.interp(F, lnR, HR), np.interp(F, lnR, RR)
    dHt = np.array(fit_pair["H_top"]) - hr[:, None]
    dHb = np.array(fit_pair["H_bottom"]) - hr[None, :]
    drho = np.array(fit_pair["rho"]) - (rr[:, None] + rr[None, :])
    return {"kind": "hybrid", "row": {"nodes": [{k: n[k] for k in ("Fm", "H_eff", "rho")} for n in fit_row["nodes"]]},
            "Fm_nodes": fit_pair["Fm_nodes"], "dH_top": dHt.tolist(), "dH_bottom": dHb.tolist(), "drho": drho.tolist(),
            "rule": "H_top = H_row(Fm_top) + dH_top(Fm_top, Fm_bottom), H_bottom = H_row(Fm_bottom) + dH_bottom(...), "
                    "rho = rho_row(Fm_top) + rho_row(Fm_bottom) + drho(...); H_row, rho_row linear in ln Fm on the "
                    "row fit's nodes, the corrections bilinear in (ln Fm_top, ln Fm_bottom) on the pair fit's"}


def _lookup(grid: dict, a: float, b: float) -> dict:
    for (x, y), r in grid.items():
        if math.isclose(x, a, rel_tol=1e-9) and math.isclose(y, b, rel_tol=1e-9):
            return r
    raise KeyError(f"no free-space gait at (Fm_top, Fm_bottom) = ({a}, {b})")


def _bilinear(lnF: np.ndarray, table: np.ndarray, x, y):
    """Bilinear interpolation of ``table`` over (ln Fm_top, ln Fm_bottom)
    nodes ``lnF`` at (x, y) (arrays, inside the grid)."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    i = np.clip(np.searchsorted(lnF, x, side="right") - 1, 0, lnF.size - 2)
    j = np.clip(np.searchsorted(lnF, y, side="right") - 1, 0, lnF.size - 2)
    f = (x - lnF[i]) / (lnF[i + 1] - lnF[i])
    g = (y - lnF[j]) / (lnF[j + 1] - lnF[j])
    return ((1 - f) * ((1 - g) * table[i, j] + g * table[i, j + 1])
            + f * ((1 - g) * table[i + 1, j] + g * table[i + 1, j + 1]))


def _cell(x: float, X: list) -> tuple:
    """(cell index, fraction) of x on the ascending node list X."""
    i = min(max(bisect.bisect_right(X, x) - 1, 0), len(X) - 2)
    return i, (x - X[i]) / (X[i + 1] - X[i])


def _bil1(x: float, y: float, X: list, T: list) -> float:
    """Bilinear interpolation of the nested list T on nodes X × X (floats)."""
    i, f = _cell(x, X)
    j, g = _cell(y, X)
    r0, r1 = T[i], T[i + 1]
    return (1 - f) * ((1 - g) * r0[j] + g * r0[j + 1]) + f * ((1 - g) * r1[j] + g * r1[j + 1])


# --------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------


def fold_pose(eta, theta):
    """(η, θ) with θ folded into [−π/2, π/2]: a swimmer pointing backwards
    is the same one rotated by π, (y0, θ) ≡ (−y0, θ − π) (η flips with y0;
    y_max is π-periodic)."""
    eta = np.asarray(eta, float)
    th = np.mod(np.asarray(theta, float) + math.pi, 2.0 * math.pi) - math.pi  # [-π, π)
    back = np.abs(th) > 0.5 * math.pi
    th = np.where(back, th - np.sign(th) * math.pi, th)
    return np.where(back, -eta, eta), th


class ChannelStiffnessModel:
    """(U, V, Ω, P) of the environments' swimmer in their channel over
    (Fm_top, Fm_bottom, η, θ), as an equivalent rigid row (module
    docstring).  ``load()`` reads ``data/channel_stiffness.json`` and the
    rigid channel map it names."""

    def __init__(self, spec: dict, rigid_map=None, kind: str | None = None):
        from .channel_map import load_rows

        if spec.get("format") != MODEL_FORMAT:
            raise ValueError(f"not a channel stiffness model ({spec.get('format')!r}, want {MODEL_FORMAT!r})")
        self.spec = spec
        fit = spec["fit"] if kind is None else spec["fits"][kind]
        self.kind = fit.get("kind", "row")
        if self.kind not in ("row", "pair", "hybrid"):
            raise ValueError(f"unknown fit kind {self.kind!r}")
        if self.kind in ("row", "hybrid"):
            nodes = fit["nodes"] if self.kind == "row" else fit["row"]["nodes"]
            self.Fm_nodes = np.array([n["Fm"] for n in nodes])
            self.H_eff_nodes = np.array([n["H_eff"] for n in nodes])
            self.rho_nodes = np.array([n["rho"] for n in nodes])
            self.lnFm_nodes = np.log(self.Fm_nodes)
        if self.kind == "pair":
            self.Fm_nodes = np.array(fit["Fm_nodes"], float)
            self.lnFm_nodes = np.log(self.Fm_nodes)
            self.H_top_table, self.H_bottom_table = np.array(fit["H_top"]), np.array(fit["H_bottom"])
            self.rho_table = np.array(fit["rho"])
        if self.kind == "hybrid":
            self.lnFm_pair = np.log(np.array(fit["Fm_nodes"], float))
            if not (np.isclose(self.lnFm_pair[0], self.lnFm_nodes[0]) and np.isclose(self.lnFm_pair[-1],
                                                                                    self.lnFm_nodes[-1])):
                raise ValueError("hybrid fit: the row and pair nodes must span the same Fm range")
            self.dH_top, self.dH_bottom = np.array(fit["dH_top"]), np.array(fit["dH_bottom"])
            self.drho = np.array(fit["drho"])
        self.map = load_rows() if rigid_map is None else rigid_map
        if self.map.layout.name != "rows_eta":
            raise ValueError("the channel stiffness model reads a rows_eta channel map")
        for k in ("A", "L", "Nm", "mode", "W"):
            if self.map.fixed[k] != spec["fixed"][k]:
                raise ValueError(f"the rigid map is for {k}={self.map.fixed[k]!r}, the model for {spec['fixed'][k]!r}")
        self.Fm_min, self.Fm_max = float(self.Fm_nodes[0]), float(self.Fm_nodes[-1])

    @classmethod
    def load(cls, path=None, rigid_map=None, kind: str | None = None) -> "ChannelStiffnessModel":
        import json

        path = Path(DEFAULT_MODEL if path is None else path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no channel stiffness model; build it with {BUILD_COMMAND}")
        with open(path) as fh:
            return cls(json.load(fh), rigid_map, kind)

    def _check_Fm(self, name, Fm):
        Fm = np.asarray(Fm, float)
        bad = ~((Fm >= self.Fm_min * (1 - 1e-12)) & (Fm <= self.Fm_max * (1 + 1e-12)))  # NaN is bad
        if bad.any():
            v = float(np.broadcast_to(Fm, bad.shape)[bad][0])
            raise OutOfGridError(f"{name}={v!r} is outside the channel stiffness model's Fm range "
                                 f"[{self.Fm_min:g}, {self.Fm_max:g}]", point={name: v},
                                 axes={name: (self.Fm_min, self.Fm_max)})
        return np.clip(Fm, self.Fm_min, self.Fm_max)

    def heights(self, Fm_top, Fm_bottom):
        """The equivalent rigid rows' heights (H_top, H_bottom) [λ] and the
        relative power excess (1) at (Fm_top, Fm_bottom): per row, linear in
        ln Fm between the fitted nodes (``kind == "row"``), or per pair,
        bilinear in (ln Fm_top, ln Fm_bottom) (``"pair"``), or per row
        plus the pair fit's bilinear correction (``"hybrid"``, ``hybrid_fit``);
        ``OutOfGridError`` outside the nodes."""
        lt = np.log(self._check_Fm("Fm_top", Fm_top))
        lb = np.log(self._check_Fm("Fm_bottom", Fm_bottom))
        if self.kind in ("row", "hybrid"):
            ht = np.interp(lt, self.lnFm_nodes, self.H_eff_nodes)
            hb = np.interp(lb, self.lnFm_nodes, self.H_eff_nodes)
            ex = np.interp(lt, self.lnFm_nodes, self.rho_nodes) + np.interp(lb, self.lnFm_nodes, self.rho_nodes)
            if self.kind == "hybrid":
                F = self.lnFm_pair
                ht = ht + _bilinear(F, self.dH_top, lt, lb)
                hb = hb + _bilinear(F, self.dH_bottom, lt, lb)
                ex = ex + _bilinear(F, self.drho, lt, lb)
            return ht, hb, ex
        return (_bilinear(self.lnFm_nodes, self.H_top_table, lt, lb),
                _bilinear(self.lnFm_nodes, self.H_bottom_table, lt, lb),
                _bilinear(self.lnFm_nodes, self.rho_table, lt, lb))

    def heights1(self, Fm_top: float, Fm_bottom: float) -> tuple:
        """``heights`` for two floats, in plain Python (a few µs: the
        environments' hot path).  With the env's rigid-row table
        (``flagenv.envs.steer_model.SurrogateModel.velocity(h_top, h_bottom,
        y, theta)``, the same rows_eta map) the swimmer's U, V, Ω are those
        at (h_top, h_bottom) and P is that table's times (1 + excess)."""
        if not (self.Fm_min * (1 - 1e-12) <= Fm_top <= self.Fm_max * (1 + 1e-12)):
            self._check_Fm("Fm_top", Fm_top)
        if not (self.Fm_min * (1 - 1e-12) <= Fm_bottom <= self.Fm_max * (1 + 1e-12)):
            self._check_Fm("Fm_bottom", Fm_bottom)
        lt = math.log(min(max(Fm_top, self.Fm_min), self.Fm_max))
        lb = math.log(min(max(Fm_bottom, self.Fm_min), self.Fm_max))
        if not hasattr(self, "_py"):
            self._py = {k: np.asarray(v).tolist() for k, v in vars(self).items()
                        if k in ("lnFm_nodes", "H_eff_nodes", "rho_nodes", "H_top_table", "H_bottom_table",
                                 "rho_table", "lnFm_pair", "dH_top", "dH_bottom", "drho")}
        py = self._py

        if self.kind == "pair":
            X = py["lnFm_nodes"]
            return (_bil1(lt, lb, X, py["H_top_table"]), _bil1(lt, lb, X, py["H_bottom_table"]),
                    _bil1(lt, lb, X, py["rho_table"]))
        X = py["lnFm_nodes"]
        i, f = _cell(lt, X)
        j, g = _cell(lb, X)
        H, R = py["H_eff_nodes"], py["rho_nodes"]
        ht, hb = H[i] + f * (H[i + 1] - H[i]), H[j] + g * (H[j + 1] - H[j])
        ex = R[i] + f * (R[i + 1] - R[i]) + R[j] + g * (R[j + 1] - R[j])
        if self.kind == "hybrid":
            P = py["lnFm_pair"]
            ht += _bil1(lt, lb, P, py["dH_top"])
            hb += _bil1(lt, lb, P, py["dH_bottom"])
            ex += _bil1(lt, lb, P, py["drho"])
        return ht, hb, ex

    def cycle_mean(self, Fm_top, Fm_bottom, eta, theta, *, per_phase: bool = False) -> dict:
        """Cycle means U, V [λ/T, body frame: U along the body's axis, V
        across it toward the upper row], Omega [rad/T, counter-clockwise]
        and P [μλ²/T²] of the periodic gait at rows (Fm_top, Fm_bottom),
        offset y0 = eta · y_max(theta) [λ] and body angle theta [rad] (any
        angle; folded into [−π/2, π/2]).  Scalars or arrays (broadcast
        together; floats back for scalars).  ``per_phase``: also the
        equivalent rigid row's per-phase arrays U_t, V_t, Omega_t, power_t
        (last axis: the map's phases; the rigid row's phase, not the elastic
        one's).  ``OutOfGridError`` for Fm outside [0.01, 10] or |eta| > 1."""
        eta_f, th_f = fold_pose(eta, theta)
        ht, hb, ex = self.heights(Fm_top, Fm_bottom)
        excess = 1.0 + ex
        pt = {"H_top": ht, "H_bottom": hb, "eta": eta_f, "theta": th_f}
        per = {f: self.map.interpolate(f, **pt) for f in ("U_t", "V_t", "Omega_t", "power_t")}
        per["power_t"] = per["power_t"] * np.asarray(excess)[..., None]
        out = {"U": per["U_t"].mean(axis=-1), "V": per["V_t"].mean(axis=-1), "Omega": per["Omega_t"].mean(axis=-1),
               "P": per["power_t"].mean(axis=-1)}
        scalar = all(np.ndim(x) == 0 for x in (Fm_top, Fm_bottom, eta, theta))
        if scalar:
            out = {k: float(v) for k, v in out.items()}
        if per_phase:
            out.update({k: (v[0] if scalar and v.ndim > 1 else v) for k, v in per.items()})
        return out

    def scales(self, eta_max: float = 1.0, n_eta: int = 21, n_theta: int = 33) -> dict:
        """The model's largest |Ω| [rad/T] and its U range [λ/T] over every
        Fm node pair and a (η, θ) grid with |η| ≤ eta_max: the error bar's
        denominators."""
        F = self.Fm_nodes
        e = np.linspace(-eta_max, eta_max, n_eta)
        t = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n_theta)
        Ft, Fb, E, T = np.meshgrid(F, F, e, t, indexing="ij")
        c = self.cycle_mean(Ft, Fb, E, T)
        return {"max_abs_Omega": float(np.abs(c["Omega"]).max()), "U_min": float(c["U"].min()),
                "U_max": float(c["U"].max()), "U_range": float(c["U"].max() - c["U"].min()), "eta_max": eta_max,
                "grid": f"Fm_top, Fm_bottom on the {F.size} H_eff nodes; eta: {n_eta} points on [-{eta_max:g}, "
                        f"{eta_max:g}]; theta: {n_theta} points on [-pi/2, pi/2]"}


# --------------------------------------------------------------------------
# the hidden hair state, per row
# --------------------------------------------------------------------------


RATE_FIELDS = ("U", "V", "Omega")
# the mirror: the lower row's rate term is the upper row's with V and Ω negated
RATE_SIGN_BOTTOM = {"U": 1.0, "V": -1.0, "Omega": -1.0}


class RowHairState:
    """One hidden hair state per row, φ [ln Fm], after the 1-D stiffness
    mode (``transient``): φ relaxes toward the row's material ln Fm*,

        dφ/dt = −(φ − φ*) / τ_d          [τ in beats T, d = softening (φ* > φ) or stiffening]

    exactly over a substep of fixed target, and the velocities are the
    steady model's at the materials' own (Fm_top*, Fm_bottom*) plus a term
    in each row's rate of change of shape,

        X = X_ss(Fm_top*, Fm_bottom*, η, θ) + k_X,d(top) dφ_top/dt + s_X k_X,d(bottom) dφ_bottom/dt

    for X = U, V [λ/T], Ω [rad/T] (k in λ, λ, rad per unit ln Fm; s_U = 1,
    s_V = s_Ω = −1: the lower row is the upper one mirrored), dφ/dt the
    substep's mean rate.  Power is quasi-static.  ``params``: {"tau":
    {d: τ}, "k_U" / "k_V" / "k_Omega": {d: k}} for the upper row
    (``fit_rate_terms``), by default the shipped model's
    ``hidden_state.params``.  ``mode``: "rate" (the above), "quasi_static"
    (φ = φ* at once, no rate term; the default: on the two step responses
    held out from the rate fit it is the better of the two, see
    ``hidden_state`` in the model file) or "effective" (the model read at
    Fm = exp(φ) of each row, relaxing with the 1-D model's τ, no rate term:
    the rule the 1-D docs found wanting, kept for the comparison)."""

    MODES = ("rate", "quasi_static", "effective")

    def __init__(self, model: ChannelStiffnessModel, params: dict | None = None, mode: str = "quasi_static"):
        if mode not in self.MODES:
            raise ValueError(f"mode={mode!r} is not one of {self.MODES}")
        self.model, self.mode = model, mode
        if mode == "rate":
            if params is None:
                params = model.spec.get("hidden_state", {}).get("params")
                if params is None:
                    raise ValueError("no rate-term parameters: pass params= (fit_rate_terms) or load a model "
                                     "file with hidden_state.params")
            self.params = params
        elif mode == "effective":
            from .transient import load_transient_model

            self.params = load_transient_model()

    def _tau(self, phi: float, target: float) -> float:
        d = "softening" if target > phi else "stiffening"
        if self.mode == "effective":
            return float(self.params.tau_at(d, target))
        return float(self.params["tau"][d])

    def _relax(self, phi, tgt, dt):
        if phi == tgt:
            return tgt, tgt, 0.0, "softening"
        d = "softening" if tgt > phi else "stiffening"
        tau = self._tau(phi, tgt)
        mid = tgt + (phi - tgt) * math.exp(-0.5 * dt / tau)
        end = tgt + (phi - tgt) * math.exp(-dt / tau)
        return end, mid, (end - phi) / dt, d

    def step(self, phi_top, phi_bottom, Fm_top, Fm_bottom, eta, theta, dt: float):
        """Advance both rows' states by dt [T] toward the materials
        (Fm_top, Fm_bottom); returns (phi_top, phi_bottom, {U, V, Omega, P}
        over the substep)."""
        tt, tb = math.log(Fm_top), math.log(Fm_bottom)
        if self.mode == "quasi_static":
            return tt, tb, self.model.cycle_mean(Fm_top, Fm_bottom, eta, theta)
        et, mt, rt, dt_ = self._relax(phi_top, tt, dt)
        eb, mb, rb, db_ = self._relax(phi_bottom, tb, dt)
        if self.mode == "effective":
            lo, hi = math.log(self.model.Fm_min), math.log(self.model.Fm_max)
            c = self.model.cycle_mean(math.exp(min(max(mt, lo), hi)), math.exp(min(max(mb, lo), hi)), eta, theta)
            return et, eb, c
        c = dict(self.model.cycle_mean(Fm_top, Fm_bottom, eta, theta))
        for f in RATE_FIELDS:
            k = self.params["k_" + f]
            c[f] += k[dt_] * rt + RATE_SIGN_BOTTOM[f] * k[db_] * rb
        return et, eb, c

    def beats(self, Fm_a: tuple, Fm_b: tuple, eta, theta, n: int, substeps: int = 16) -> dict:
        """Per-beat means of U, V, Omega, P over n beats after a switch from
        settled rows Fm_a = (top, bottom) to Fm_b at beat phase 0."""
        return self.sequence(Fm_a, [tuple(Fm_b)], n, eta, theta, substeps)

    def sequence(self, Fm_start: tuple, schedule, hold: int, eta, theta, substeps: int = 16) -> dict:
        """Per-beat means of U, V, Omega, P from settled rows ``Fm_start``
        through ``schedule`` ((Fm_top, Fm_bottom) pairs, each held for
        ``hold`` beats, switched at beat phase 0)."""
        pt, pb = math.log(Fm_start[0]), math.log(Fm_start[1])
        rec = {k: [] for k in ("U", "V", "Omega", "P")}
        for top, bottom in schedule:
            for _ in range(hold):
                acc = {k: 0.0 for k in rec}
                for _ in range(substeps):
                    pt, pb, c = self.step(pt, pb, top, bottom, eta, theta, 1.0 / substeps)
                    for k in acc:
                        acc[k] += c[k] / substeps
                for k in rec:
                    rec[k].append(acc[k])
        return rec


def _beat_rates(dphi: float, tau: float, n: int) -> np.ndarray:
    """Per-beat mean dφ/dt over beats 1..n after a jump of the target by
    dphi at t = 0, relaxing at τ [T]: dphi (e^{−(i−1)/τ} − e^{−i/τ})."""
    i = np.arange(1, n + 1)
    return dphi * (np.exp(-(i - 1) / tau) - np.exp(-i / tau))


def fit_rate_terms(steps, U_scale: float, Omega_scale: float, V_scale: float | None = None) -> dict:
    """τ_d and k_X,d (``RowHairState``) per direction from FSI step
    responses (``solve_step`` results, one row switched in each): for each
    τ on a log grid over [0.02, 10] T, the k's are the linear least
    squares of the FSI's per-beat excess over its own settled gait b
    against the per-beat rate; τ minimises the summed squared residuals of
    U / U_scale, V / V_scale and Ω / Omega_scale.  The lower row's switches
    enter mirrored (V, Ω negated)."""
    V_scale = U_scale if V_scale is None else V_scale
    scale = {"U": U_scale, "V": V_scale, "Omega": Omega_scale}
    by_dir = {"softening": [], "stiffening": []}
    for r in steps:
        p = r["point"]
        top = p["Fm_top_a"] != p["Fm_top_b"]
        bottom = p["Fm_bottom_a"] != p["Fm_bottom_b"]
        if top == bottom:
            raise ValueError(f"fit_rate_terms: a step switches exactly one row, not {p}")
        a, b = (p["Fm_top_a"], p["Fm_top_b"]) if top else (p["Fm_bottom_a"], p["Fm_bottom_b"])
        dphi = math.log(b) - math.log(a)
        sign = {f: 1.0 if top else RATE_SIGN_BOTTOM[f] for f in RATE_FIELDS}
        exc = {f: sign[f] * (np.asarray(r["beat"][f]) - r["settled_b"][f]) for f in RATE_FIELDS}
        by_dir["softening" if dphi > 0 else "stiffening"].append((dphi, exc))
    taus = np.geomspace(0.02, 10.0, 400)
    out = {"tau": {}, "k_U": {}, "k_V": {}, "k_Omega": {}, "residual": {}}
    for d, recs in by_dir.items():
        if not recs:
            raise ValueError(f"fit_rate_terms: no {d} step")
        best = None
        for tau in taus:
            ks, res = {}, 0.0
            for f in RATE_FIELDS:
                x = np.concatenate([_beat_rates(dp, tau, len(e[f])) for dp, e in recs])
                y = np.concatenate([e[f] for _, e in recs])
                k = float(x @ y / (x @ x))
                ks[f] = k
                res += float(np.sum(((y - k * x) / scale[f]) ** 2))
            if best is None or res < best[0]:
                best = (res, tau, ks)
        out["tau"][d] = float(best[1])
        for f in RATE_FIELDS:
            out["k_" + f][d] = best[2][f]
        out["residual"][d] = best[0]
    out["rule"] = ("tau on a 400-point log grid over [0.02, 10] T, k by linear least squares of the FSI's per-beat "
                   "excess over its settled gait b; per direction; for the upper row (the lower one mirrored)")
    return out


# --------------------------------------------------------------------------
# held-out points and errors
# --------------------------------------------------------------------------


def held_out_points(inner: int = 16, outer: int = 8, seed: int = 2026, eta_inner: float = 0.5,
                    eta_outer: float = 0.9, levels=ENV_FM_LEVELS) -> list:
    """Held-out gait points: ``inner`` poses with |η| ≤ eta_inner and
    ``outer`` with eta_inner < |η| ≤ eta_outer, θ uniform on
    [−π/2 + 0.05, π/2 − 0.05], each row's Fm drawn from ``levels`` (the
    environments' five stiffness levels) with unequal rows, by a seeded RNG
    of its own.  No point is a node of any fit (the fit is in free space)."""
    rng = np.random.default_rng(seed)
    pts = []
    for n, lo, hi in ((inner, 0.0, eta_inner), (outer, eta_inner, eta_outer)):
        for _ in range(n):
            eta = float(rng.uniform(lo, hi) * rng.choice([-1.0, 1.0]))
            th = float(rng.uniform(-0.5 * math.pi + 0.05, 0.5 * math.pi - 0.05))
            i, j = rng.choice(len(levels), 2, replace=False)
            pts.append({"Fm_top": float(levels[i]), "Fm_bottom": float(levels[j]), "eta": round(eta, 4),
                        "theta": round(th, 4)})
    return pts


def held_out_errors(model: ChannelStiffnessModel, solved, rigid: dict | None = None) -> dict:
    """Per point and summary: |ΔΩ| / max|Ω_model| and |ΔU| / U range of the
    model (``scales`` over the whole channel, |η| ≤ 1; the ``*_b`` columns
    over |η| ≤ 0.5 only, a stricter bar), |ΔV| [λ/T], |ΔP| / P, for
    |η| ≤ 0.5 and beyond.  ``rigid``: optional ``rigid_points`` key -> the
    rigid solver's result at the point's H_eff pair (``channel_map.
    solve_point``), to split the equivalent row's error from the map's
    interpolation."""
    from ._build import point_key
    from .channel_map import ETA_AXES

    sc, sb = model.scales(), model.scales(eta_max=0.5)
    rows = []
    for r in sorted(solved, key=lambda r: (abs(r["point"]["eta"]), r["point"]["theta"])):
        p = r["point"]
        m = model.cycle_mean(p["Fm_top"], p["Fm_bottom"], p["eta"], p["theta"])
        ht, hb, _ = (float(v) for v in model.heights(p["Fm_top"], p["Fm_bottom"]))
        row = {"point": p, "U_fsi": r["U"], "V_fsi": r["V"], "Omega_fsi": r["Omega"], "P_fsi": r["power"],
               "U_model": m["U"], "V_model": m["V"], "Omega_model": m["Omega"], "P_model": m["P"],
               "err_U": abs(m["U"] - r["U"]) / sc["U_range"], "err_Omega": abs(m["Omega"] - r["Omega"]) / sc["max_abs_Omega"],
               "err_U_b": abs(m["U"] - r["U"]) / sb["U_range"],
               "err_Omega_b": abs(m["Omega"] - r["Omega"]) / sb["max_abs_Omega"],
               "abs_err_V": abs(m["V"] - r["V"]), "err_P": abs(m["P"] - r["power"]) / r["power"],
               "H_eff_top": ht, "H_eff_bottom": hb, "beats": r["beats"], "wall_s": r["wall_s"]}
        if rigid is not None:
            q = rigid[point_key(rigid_point(model, p), ETA_AXES)]
            q = {k[:-2]: float(np.mean(q[k])) for k in ("U_t", "Omega_t")}
            row.update({"U_rigid_exact": q["U"], "Omega_rigid_exact": q["Omega"],
                        "err_U_row": abs(q["U"] - r["U"]) / sc["U_range"],
                        "err_Omega_row": abs(q["Omega"] - r["Omega"]) / sc["max_abs_Omega"],
                        "err_U_interp": abs(m["U"] - q["U"]) / sc["U_range"],
                        "err_Omega_interp": abs(m["Omega"] - q["Omega"]) / sc["max_abs_Omega"]})
        rows.append(row)

    def summary(sel):
        if not sel:
            return {"count": 0}
        out = {"count": len(sel)}
        for k in ("err_U", "err_Omega", "err_U_b", "err_Omega_b", "abs_err_V", "err_P", "err_U_row",
                  "err_Omega_row", "err_U_interp", "err_Omega_interp"):
            if k in sel[0]:
                v = np.array([s[k] for s in sel])
                out["max_" + k], out["rms_" + k] = float(v.max()), float(np.sqrt(np.mean(v ** 2)))
        return out

    inner = [r for r in rows if abs(r["point"]["eta"]) <= 0.5]
    outer = [r for r in rows if abs(r["point"]["eta"]) > 0.5]
    return {"scales": sc, "scales_inner": sb, "inner": summary(inner), "outer": summary(outer), "per_point": rows,
            "definitions": {"err_U": "|U_model - U_fsi| / (U_max - U_min of the model over the channel, |eta| <= 1)",
                            "err_Omega": "|Omega_model - Omega_fsi| / max |Omega_model| over the channel (|eta| <= 1)",
                            "*_b": "the same over the model's scales at |eta| <= 0.5 only",
                            "err_P": "|P_model - P_fsi| / P_fsi", "abs_err_V": "|V_model - V_fsi| [λ/T]",
                            "*_row": "the rigid solver (ChannelBEM) at the point's H_eff pair against the FSI: the "
                                     "equivalent row's own error", "*_interp": "the model against that rigid solve: "
                                     "the rigid map's interpolation error"},
            "target": "err_U <= 0.05 and err_Omega <= 0.05 for |eta| <= 0.5"}


def rigid_point(model: ChannelStiffnessModel, p: dict) -> dict:
    """The rigid map's point (H_top, H_bottom, η, θ) of a gait point: its
    equivalent heights, rounded to 1e-6 λ (a store key)."""
    ht, hb, _ = (float(v) for v in model.heights(p["Fm_top"], p["Fm_bottom"]))
    eta, th = (float(v) for v in fold_pose(p["eta"], p["theta"]))
    return {"H_top": round(ht, 6), "H_bottom": round(hb, 6), "eta": eta, "theta": th}


_LOADED: dict = {}


def load_default(path=None) -> ChannelStiffnessModel:
    """The shipped model (cached per process and path)."""
    key = str(DEFAULT_MODEL if path is None else path)
    if key not in _LOADED:
        _LOADED[key] = ChannelStiffnessModel.load(key)
    return _LOADED[key]


__all__ = ["ChannelStiffnessModel", "RowHairState", "OutOfGridError", "solve_gait", "solve_step", "solve_stage",
           "synthetic_solve", "solve_sequence", "switching_schedule", "fit_rate_terms", "fit_equivalent_rows", "fit_equivalent_pairs", "hybrid_fit", "held_out_points", "held_out_errors", "fold_pose",
           "load_default", "FM_NODES", "ENV_FM_LEVELS", "FREE_FIXED", "CHANNEL_FIXED", "DEFAULT_MODEL"]
