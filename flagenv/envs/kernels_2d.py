"""Numba kernels for the 2-D steps: the single env's
``SwimmerPoseEnv._advance`` arithmetic (per-row lag or rate limit, the
surrogate's multilinear velocities with the same folding and clamping as
``steer_model.SurrogateModel.velocity``, exact arcs, Poiseuille flow, hard
contact), compiled once (``cache=True``).

- ``advance_one``: one env, one control step (the single env's hot path);
- ``advance_batch``: every env of a batch, one control step (the planner's);
- ``step_batch``: the vector env's whole step (``vector_2d``): the advance,
  the task's reward, termination and truncation, the info columns and the
  observations, in two loops over the envs with no temporaries;
- ``decode_discrete`` / ``decode_continuous`` and ``obs_rows``: the vector
  env's action decoding and the observations of envs just reset.

Each step evaluates cos θ and sin θ once per substep: the values are reused
where the argument is the same double (the fold's angle is θ itself when
θ ∈ [−π, π]; the vector env keeps those of its state, set by ``obs_rows``
and ``step_batch``), so the results are the same to the bit as evaluating
them where they are used.  The loop over envs is inside one function
(``_advance_into``): a numba call per env, with its ~40 array arguments,
cost more than the env's arithmetic.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_FREE, KIND_WINDOW, KIND_FULL = 0, 1, 2

# the scalars of the vector env's task (``task_params``), by index into ``tp``
(TP_NAVIGATE, TP_W_POWER, TP_P_REF, TP_W_SWITCH, TP_H_MAX, TP_TOL, TP_HOLD_STEPS, TP_HOLD_BONUS, TP_W_PROGRESS,
 TP_W_WALL, TP_GAMMA, TP_SUCCESS_BONUS, TP_X_GOAL, TP_TERMINATE_ON_CONTACT, TP_CONTACT_PENALTY, TP_MAX_STEPS,
 TP_STEP_BEATS, TP_OBSERVE_FLOW, TP_OBS_UC, TP_OBS_FLOW_W, TP_W, TP_LENGTH, TP_D_REF, TP_V_REF, TP_OM_REF,
 TP_V_OBS_MAX, TP_BODY_LENGTH) = range(27)
N_TP = 27
# the float info columns of ``step_batch`` (rows of ``fo``) and the bool ones (rows of ``bo``)
FO_REWARD, FO_U, FO_V, FO_OMEGA, FO_POWER, FO_PROGRESS, FO_RPOWER, FO_SWITCH, FO_WALL, FO_BONUS = range(10)
BO_TERMINATED, BO_TRUNCATED, BO_SUCCESS, BO_CONTACT = range(4)


@njit(cache=True, inline="always")
def _cell(u, n):
    i = int(math.floor(u))
    if i > n - 2:
        i = n - 2
    if i < 0:
        i = 0
    return i, u - i


@njit(cache=True, inline="always")
def _rem2pi(x):
    """IEEE remainder of x by 2π, in [-π, π] (math.remainder, which numba lacks)."""
    p = 2.0 * math.pi
    return x - p * np.rint(x / p)


@njit(cache=True, inline="always")
def _velocity(ht, hb, y, th, c_th, s_th, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl,
              m_rc, m_gap):
    """(U, V, Ω, P) of the surrogate at rows (ht, hb) and pose (y, θ); ``c_th``,
    ``s_th`` = cos θ, sin θ (evaluated by the caller, which needs them too)."""
    # fold: the pose rotated by π when it points backwards
    t = _rem2pi(th)
    same = t == th  # θ already in [-π, π]: cos t is cos θ (sin t is sin θ, or −0 for +0: only |sin t| is used)
    ct_ = c_th if same else math.cos(t)
    yf = y
    if ct_ < 0.0:
        yf = -y
        t = t - math.pi if t > 0 else t + math.pi
        same = False
    if kind == KIND_FULL or (kind == KIND_WINDOW and abs(yf) <= y_win and abs(t) <= th_win):
        if kind == KIND_FULL:
            ym = m_hw - m_hl * abs(s_th if same else math.sin(t)) - m_rc * (ct_ if same else math.cos(t)) - m_gap
            e = yf / ym
            if e > 1.0:
                e = 1.0
            elif e < -1.0:
                e = -1.0
        else:
            e = yf / W
        i0, f0 = _cell((ht - c_lo[0]) / c_d[0], c_n[0])
        i1, f1 = _cell((hb - c_lo[1]) / c_d[1], c_n[1])
        i2, f2 = _cell((e - c_lo[2]) / c_d[2], c_n[2])
        i3, f3 = _cell((t - c_lo[3]) / c_d[3], c_n[3])
        o0 = o1 = o2 = o3 = 0.0
        for a in range(2):
            wa = f0 if a else 1.0 - f0
            for b in range(2):
                wb = wa * (f1 if b else 1.0 - f1)
                for c in range(2):
                    wc = wb * (f2 if c else 1.0 - f2)
                    for d in range(2):
                        w = wc * (f3 if d else 1.0 - f3)
                        o0 += w * C[i0 + a, i1 + b, i2 + c, i3 + d, 0]
                        o1 += w * C[i0 + a, i1 + b, i2 + c, i3 + d, 1]
                        o2 += w * C[i0 + a, i1 + b, i2 + c, i3 + d, 2]
                        o3 += w * C[i0 + a, i1 + b, i2 + c, i3 + d, 3]
        return o0, o1, o2, o3
    i0, f0 = _cell((ht - f_lo[0]) / f_d[0], f_n[0])
    i1, f1 = _cell((hb - f_lo[1]) / f_d[1], f_n[1])
    w00, w01, w10, w11 = (1 - f0) * (1 - f1), (1 - f0) * f1, f0 * (1 - f1), f0 * f1
    return (w00 * F[i0, i1, 0] + w01 * F[i0, i1 + 1, 0] + w10 * F[i0 + 1, i1, 0] + w11 * F[i0 + 1, i1 + 1, 0],
            w00 * F[i0, i1, 1] + w01 * F[i0, i1 + 1, 1] + w10 * F[i0 + 1, i1, 1] + w11 * F[i0 + 1, i1 + 1, 1],
            w00 * F[i0, i1, 2] + w01 * F[i0, i1 + 1, 2] + w10 * F[i0 + 1, i1, 2] + w11 * F[i0 + 1, i1 + 1, 2],
            w00 * F[i0, i1, 3] + w01 * F[i0, i1 + 1, 3] + w10 * F[i0 + 1, i1, 3] + w11 * F[i0 + 1, i1 + 1, 3])


@njit(cache=True, inline="always")
def _hair(h, cmd, lag, decay, rate_dH):
    """The row height after one substep toward ``cmd``: first-order lag or rate limit [λ]."""
    if lag:
        return cmd + (h - cmd) * decay
    d = cmd - h
    return cmd if abs(d) <= rate_dH else h + math.copysign(rate_dH, d)


@njit(cache=True, inline="always")
def _substep(x, y, th, c, s, h1, h2, cti, cbi, rows, tab, walls):
    """One substep of ``dt`` [T] of one env: the rows toward the commands, the
    body-frame velocities at the rows' midpoint, the pose integrated exactly
    over the step at constant (U, V, Ω + flow vorticity) plus the flow's
    advection, then the hard walls (the swimmer slides along them).
    ``c``, ``s`` = cos θ, sin θ.  Returns the new (x, y, θ, cos θ, sin θ,
    H_top, H_bottom), the substep's U, V, Ω [λ/T, rad/T] and power P, and
    the contact code (1 top, 2 bottom, 4 left, 8 right; 0 none).  The
    constants come packed (``rows``: the switching model; ``tab``: the
    tables; ``walls``: the flow and the walls), which keeps the call under
    the argument count that numba's inliner takes."""
    dt, lag, decay, rate_dH = rows
    C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap = tab
    g1 = _hair(h1, cti, lag, decay, rate_dH)
    g2 = _hair(h2, cbi, lag, decay, rate_dH)
    U, V, Om, P = _velocity(0.5 * (h1 + g1), 0.5 * (h2 + g2), y, th, c, s, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n,
                            kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap)
    x, y, th, c, s, code = _move(x, y, th, c, s, U, V, Om, dt, W, walls)
    return x, y, th, c, s, g1, g2, U, V, Om, P, code


@njit(cache=True, inline="always")
def _move(x, y, th, c, s, U, V, Om, dt, W, walls):
    """The pose after ``dt`` [T] at constant body-frame (U, V, Ω) plus the
    flow (exact arc), then the hard walls; ``c``, ``s`` = cos θ, sin θ.
    Returns (x, y, θ, cos θ, sin θ, contact code)."""
    flow_uc, flow_B, hw, r, hl, ell = walls
    uf = 0.0
    wf = 0.0
    if flow_uc != 0.0:
        s_ = 2.0 * y / W
        gam = -8.0 * flow_uc * y / (W * W)
        uf = flow_uc * (1.0 - s_ * s_)
        wf = -0.5 * gam * (1.0 - flow_B * math.cos(2.0 * th))
    k = Om + wf
    a = k * dt
    if abs(a) > 1e-9:
        sa, ca = math.sin(a), math.cos(a)
        bx = (U * sa - V * (1.0 - ca)) / k
        by = (U * (1.0 - ca) + V * sa) / k
    else:
        bx = (U - 0.5 * V * a) * dt
        by = (V + 0.5 * U * a) * dt
    x += c * bx - s * by + uf * dt
    y += s * bx + c * by
    th += a
    c, s = math.cos(th), math.sin(th)  # also the next substep's
    cab, sab = abs(c), abs(s)
    lim = hw - (hl * sab + r * cab)
    ex = hl * cab + r * sab
    code = 0
    if y > lim:
        y = lim
        code += 1
    elif y < -lim:
        y = -lim
        code += 2
    if x < ex:
        x = ex
        code += 4
    elif x > ell - ex:
        x = ell - ex
        code += 8
    return x, y, th, c, s, code


@njit(cache=True, error_model="numpy")
def _advance_into(skip, x, y, th, cth, sth, Ht, Hb, ct, cb, n_sub, dt, lag, decay, rate_dH, C, c_lo, c_d, c_n, F,
                  f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap, flow_uc, flow_B, hw, r, hl, ell,
                  xo, yo, tho, ctho, stho, Hto, Hbo, U_m, V_m, W_m, E, ncon, side, end):
    """Every env not in ``skip`` by one control step of ``n_sub`` substeps of
    ``dt`` [T], from (x, y, θ, rows) toward the commands (ct, cb) [λ]; ``cth``,
    ``sth`` = cos θ, sin θ.  The new pose (θ in [-π, π], its cos and sin) and
    rows into xo … Hbo (which may be the inputs), the
    U, V, Ω means over the substeps [λ/T, rad/T], energy E [μλ²/T],
    contacts, side-wall and end-stop hits into the rest.  One loop (a call
    per env would cost more than the env's arithmetic).  ``error_model=
    "numpy"``: no zero-divisor checks (a division by zero, which the geometry
    rules out, would give a non-finite pose, which ``step_batch`` refuses)."""
    rows = (dt, lag, decay, rate_dH)
    tab = (C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap)
    walls = (flow_uc, flow_B, hw, r, hl, ell)
    for i in range(x.size):
        if skip[i]:
            continue
        xi, yi, ti, h1, h2 = x[i], y[i], th[i], Ht[i], Hb[i]
        cti, cbi = ct[i], cb[i]
        sU = sV = sW = Ei = 0.0
        nc = 0
        sd = en = False
        c, s = cth[i], sth[i]
        for _ in range(n_sub):
            xi, yi, ti, c, s, h1, h2, U, V, Om, P, code = _substep(xi, yi, ti, c, s, h1, h2, cti, cbi, rows, tab,
                                                                   walls)
            sU += U
            sV += V
            sW += Om
            Ei += P * dt
            if code & 3:
                sd = True
                nc += 1
            if code & 12:
                en = True
                nc += 1
        tf = _rem2pi(ti)
        if tf != ti or tf == 0.0:  # (0: the sign of sin ±0)
            c, s = math.cos(tf), math.sin(tf)
        xo[i], yo[i], tho[i], ctho[i], stho[i], Hto[i], Hbo[i] = xi, yi, tf, c, s, h1, h2
        U_m[i], V_m[i], W_m[i], E[i] = sU / n_sub, sV / n_sub, sW / n_sub, Ei
        ncon[i], side[i], end[i] = nc, sd, en


@njit(cache=True)
def advance_batch(x, y, th, Ht, Hb, ct, cb, n_sub, dt, lag, decay, rate_dH, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n,
                  kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap, flow_uc, flow_B, hw, r, hl, ell):
    """Advance every env by one control step, in place on x, y, th, Ht, Hb.
    Returns (U, V, Ω means over the substeps, energy E [μλ²/T], contacts,
    side-wall hit, end-stop hit)."""
    n = x.size
    U_m = np.empty(n)
    V_m = np.empty(n)
    W_m = np.empty(n)
    E = np.empty(n)
    ncon = np.empty(n, np.int64)
    side = np.empty(n, np.bool_)
    end = np.empty(n, np.bool_)
    cth = np.empty(n)
    sth = np.empty(n)
    for i in range(n):
        cth[i], sth[i] = math.cos(th[i]), math.sin(th[i])
    _advance_into(np.zeros(n, np.bool_), x, y, th, cth, sth, Ht, Hb, ct, cb, n_sub, dt, lag, decay, rate_dH, C, c_lo,
                  c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap, flow_uc, flow_B, hw, r,
                  hl, ell, x, y, th, cth, sth, Ht, Hb, U_m, V_m, W_m, E, ncon, side, end)
    return U_m, V_m, W_m, E, ncon, side, end


@njit(cache=True)
def advance_one(x, y, th, Ht, Hb, ct, cb, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, prm, rec):
    """One env, one control step (the single env's surrogate hot path).
    ``prm``: the scalars of ``step_params``; ``rec`` (n_sub, 4): per substep
    the contact code (1 top, 2 bottom, 4 left, 8 right; 0 none) and the
    pose after it.  Returns (x, y, θ, H_top, H_bottom, U, V, Ω means, E)."""
    n_sub = int(prm[0])
    dt, lag, decay, rate_dH = prm[1], prm[2] != 0.0, prm[3], prm[4]
    kind, y_win, th_win, W = int(prm[5]), prm[6], prm[7], prm[8]
    m_hw, m_hl, m_rc, m_gap = prm[9], prm[10], prm[11], prm[12]
    flow_uc, flow_B, hw, r, hl, ell = prm[13], prm[14], prm[15], prm[16], prm[17], prm[18]
    rows = (dt, lag, decay, rate_dH)
    tab = (C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap)
    walls = (flow_uc, flow_B, hw, r, hl, ell)
    sU = sV = sW = E = 0.0
    h1, h2 = Ht, Hb
    c, s = math.cos(th), math.sin(th)
    for j in range(n_sub):
        x, y, th, c, s, h1, h2, U, V, Om, P, code = _substep(x, y, th, c, s, h1, h2, ct, cb, rows, tab, walls)
        sU += U
        sV += V
        sW += Om
        E += P * dt
        rec[j, 0] = code
        rec[j, 1] = x
        rec[j, 2] = y
        rec[j, 3] = th
    return x, y, _rem2pi(th), h1, h2, sU / n_sub, sV / n_sub, sW / n_sub, E


# -- the vector env's step -----------------------------------------------------------------------------------------
@njit(cache=True)
def decode_discrete(a, levels, ct, cb):
    """Row commands [λ] from level indices ``a`` (n, 2) into ``ct``, ``cb``;
    False (nothing written) when an index is outside ``levels``."""
    n_lv = levels.size
    for i in range(a.shape[0]):
        if a[i, 0] < 0 or a[i, 0] >= n_lv or a[i, 1] < 0 or a[i, 1] >= n_lv:
            return False
    for i in range(a.shape[0]):
        ct[i] = levels[a[i, 0]]
        cb[i] = levels[a[i, 1]]
    return True


@njit(cache=True)
def decode_continuous(a, H_max, ct, cb):
    """Row commands 0.5 (a + 1) H_max [λ] from ``a`` (n, 2) in [-1, 1] into
    ``ct``, ``cb``; False (nothing written) when a value is outside [-1, 1] or NaN."""
    for i in range(a.shape[0]):
        for j in range(2):
            v = np.float64(a[i, j])
            if not (v >= -1.0 and v <= 1.0):
                return False
    for i in range(a.shape[0]):
        ct[i] = 0.5 * (np.float64(a[i, 0]) + 1.0) * H_max
        cb[i] = 0.5 * (np.float64(a[i, 1]) + 1.0) * H_max
    return True


@njit(cache=True, error_model="numpy")
def _obs_into(out, skip, x, y, cth, sth, tx, ty, vU, vV, vW, Ht, Hb, ct, cb, hold, tp):
    """The observation rows (``SwimmerPoseEnv._obs`` and the task's last
    column) of the envs not in ``skip`` into ``out`` (n, 13 or 14) float32;
    ``cth``, ``sth`` = cos θ, sin θ."""
    H_max, d_ref, v_ref, om_ref, W = tp[TP_H_MAX], tp[TP_D_REF], tp[TP_V_REF], tp[TP_OM_REF], tp[TP_W]
    observe_flow, navigate = tp[TP_OBSERVE_FLOW] != 0.0, tp[TP_NAVIGATE] != 0.0
    u_c, W_flow, hold_steps, length = tp[TP_OBS_UC], tp[TP_OBS_FLOW_W], tp[TP_HOLD_STEPS], tp[TP_LENGTH]
    k = 13 if observe_flow else 12
    for i in range(x.size):
        if skip[i]:
            continue
        c, s = cth[i], sth[i]
        dx, dy = tx[i] - x[i], ty[i] - y[i]
        out[i, 0] = (c * dx + s * dy) / d_ref
        out[i, 1] = (-s * dx + c * dy) / d_ref
        out[i, 2] = c
        out[i, 3] = s
        out[i, 4] = 2.0 * y[i] / W
        out[i, 5] = vU[i] / v_ref
        out[i, 6] = vV[i] / v_ref
        out[i, 7] = vW[i] / om_ref
        out[i, 8] = Ht[i] / H_max
        out[i, 9] = Hb[i] / H_max
        out[i, 10] = ct[i] / H_max
        out[i, 11] = cb[i] / H_max
        if observe_flow:  # the local flow u(y) = u_c (1 − (2y/W)²) / V_REF
            sf = 2.0 * y[i] / W_flow
            out[i, 12] = u_c * (1.0 - sf * sf) / v_ref
        if navigate:
            out[i, k] = min(1.0, hold[i] / hold_steps)
        else:
            out[i, k] = min(max(x[i] / length, 0.0), 1.0)


@njit(cache=True)
def obs_rows(out, idx, x, y, th, cth, sth, tx, ty, vU, vV, vW, Ht, Hb, ct, cb, hold, tp):
    """The observation rows ``idx`` into ``out`` (the envs just reset, or
    all), and cos θ, sin θ of those envs into ``cth``, ``sth`` (the state
    ``step_batch`` starts from)."""
    skip = np.ones(x.size, np.bool_)
    for i in idx:
        skip[i] = False
        cth[i], sth[i] = math.cos(th[i]), math.sin(th[i])
    _obs_into(out, skip, x, y, cth, sth, tx, ty, vU, vV, vW, Ht, Hb, ct, cb, hold, tp)


@njit(cache=True, error_model="numpy")
def step_batch(resetting, ctn, cbn, x, y, th, cth, sth, Ht, Hb, ct, cb, vU, vV, vW, n_steps, hold, d, tx, ty, C,
               c_lo, c_d, c_n, F, f_lo, f_d, f_n, prm, tp, sc, obs, fo, bo, ncon):
    """The vector env's step, in place on the state (x … d, with ``cth``,
    ``sth`` = cos θ, sin θ; ``tx``, ``ty`` the targets), for the envs not
    ``resetting`` (those are left alone: the caller resets them and writes
    their observation rows with ``obs_rows``).  ``ctn``, ``cbn``: the new row
    commands [λ]; ``prm``: ``step_params``; ``tp``: ``task_params``; ``sc``
    (11, n) float64 scratch.  Writes the
    observations ``obs``, the float columns ``fo`` (FO_*: reward, U, V, Ω,
    power, the reward terms), the bool ones ``bo`` (BO_*: terminated,
    truncated, success, contact) and the contact counts ``ncon`` (all zero
    for resetting envs).  Returns 0, or 1 (state untouched) when a step
    is not finite or faster than V_OBS_MAX."""
    n = x.size
    n_sub = int(prm[0])
    dt, lag, decay, rate_dH = prm[1], prm[2] != 0.0, prm[3], prm[4]
    kind, y_win, th_win, W = int(prm[5]), prm[6], prm[7], prm[8]
    m_hw, m_hl, m_rc, m_gap = prm[9], prm[10], prm[11], prm[12]
    flow_uc, flow_B, hw, r, hl, ell = prm[13], prm[14], prm[15], prm[16], prm[17], prm[18]
    v_max, bl = tp[TP_V_OBS_MAX], tp[TP_BODY_LENGTH]
    side = bo[BO_TRUNCATED]  # scratch until the second loop (side- and end-wall hits)
    end = bo[BO_SUCCESS]
    # 1. advance into the scratch, and check
    _advance_into(resetting, x, y, th, cth, sth, Ht, Hb, ctn, cbn, n_sub, dt, lag, decay, rate_dH, C, c_lo, c_d, c_n,
                  F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap, flow_uc, flow_B, hw, r, hl, ell,
                  sc[0], sc[1], sc[2], sc[9], sc[10], sc[3], sc[4], sc[5], sc[6], sc[7], sc[8], ncon, side, end)
    bad = False
    for i in range(n):
        if not resetting[i] and (not (math.isfinite(sc[0, i]) and math.isfinite(sc[1, i])) or abs(sc[5, i]) > v_max
                                 or abs(sc[6, i]) > v_max or abs(sc[7, i]) * bl > v_max):
            bad = True
    if bad:
        return 1
    # 2. commit, reward, termination, observations
    navigate = tp[TP_NAVIGATE] != 0.0
    w_power, P_ref, w_switch, H_max = tp[TP_W_POWER], tp[TP_P_REF], tp[TP_W_SWITCH], tp[TP_H_MAX]
    tol, hold_steps, hold_bonus = tp[TP_TOL], tp[TP_HOLD_STEPS], tp[TP_HOLD_BONUS]
    w_progress, w_wall, gamma, success_bonus = tp[TP_W_PROGRESS], tp[TP_W_WALL], tp[TP_GAMMA], tp[TP_SUCCESS_BONUS]
    x_goal, term_contact, contact_penalty = tp[TP_X_GOAL], tp[TP_TERMINATE_ON_CONTACT] != 0.0, tp[TP_CONTACT_PENALTY]
    max_steps, step_beats = int(tp[TP_MAX_STEPS]), tp[TP_STEP_BEATS]
    for i in range(n):
        if resetting[i]:
            for k in range(10):
                fo[k, i] = 0.0
            for k in range(4):
                bo[k, i] = False
            ncon[i] = 0
            continue
        x0 = x[i]
        Ei = sc[8, i]
        dcmd = abs(ctn[i] - ct[i]) + abs(cbn[i] - cb[i])
        x[i], y[i], th[i], Ht[i], Hb[i] = sc[0, i], sc[1, i], sc[2, i], sc[3, i], sc[4, i]
        cth[i], sth[i] = sc[9, i], sc[10, i]
        ct[i], cb[i] = ctn[i], cbn[i]
        vU[i], vV[i], vW[i] = sc[5, i], sc[6, i], sc[7, i]
        n_steps[i] += 1
        r_power = -w_power * Ei / P_ref
        r_switch = -w_switch * dcmd / H_max
        sd, en = side[i], end[i]
        if navigate:
            di = math.hypot(tx[i] - x[i], ty[i] - y[i])
            hold_prev = hold[i]
            hi = hold_prev + 1 if di <= tol else 0
            success = hi >= hold_steps
            phi = 0.0 if success else hold_bonus * hi
            r_prog = w_progress * (d[i] - di)
            r_wall = -w_wall if ncon[i] > 0 else 0.0
            r_bonus = gamma * phi - hold_bonus * hold_prev + (success_bonus if success else 0.0)
            hold[i] = hi
            d[i] = di
            terminated = success
        else:
            success = x[i] >= x_goal
            failed = sd and term_contact and not success
            r_prog = w_progress * (x[i] - x0)
            r_wall = (-contact_penalty if sd else 0.0) - (w_wall if en else 0.0)
            r_bonus = success_bonus if success else 0.0
            terminated = success or failed
        fo[FO_REWARD, i] = r_prog + r_power + r_switch + r_wall + r_bonus
        fo[FO_U, i], fo[FO_V, i], fo[FO_OMEGA, i] = vU[i], vV[i], vW[i]
        fo[FO_POWER, i] = Ei / step_beats
        fo[FO_PROGRESS, i], fo[FO_RPOWER, i], fo[FO_SWITCH, i] = r_prog, r_power, r_switch
        fo[FO_WALL, i], fo[FO_BONUS, i] = r_wall, r_bonus
        bo[BO_TERMINATED, i] = terminated
        bo[BO_TRUNCATED, i] = max_steps >= 0 and not terminated and n_steps[i] >= max_steps
        bo[BO_SUCCESS, i] = success
        bo[BO_CONTACT, i] = ncon[i] > 0
    _obs_into(obs, resetting, x, y, cth, sth, tx, ty, vU, vV, vW, Ht, Hb, ct, cb, hold, tp)
    return 0


# -- the stiffness mode (action_mode="stiffness"): the rows' rigidity at the fixed height -----------------------
@njit(cache=True, inline="always")
def _node_cell(x, X):
    """(cell index, fraction) of x on the ascending nodes X (``channel_stiffness._cell``: bisect_right, clamped)."""
    n = X.size
    i = 0
    while i < n and X[i] <= x:  # bisect_right
        i += 1
    i -= 1
    if i > n - 2:
        i = n - 2
    if i < 0:
        i = 0
    return i, (x - X[i]) / (X[i + 1] - X[i])


@njit(cache=True, inline="always")
def _bil_nodes(x, y, X, T):
    i, f = _node_cell(x, X)
    j, g = _node_cell(y, X)
    return (1 - f) * ((1 - g) * T[i, j] + g * T[i, j + 1]) + f * ((1 - g) * T[i + 1, j] + g * T[i + 1, j + 1])


@njit(cache=True, inline="always")
def _equivalent_rows(lt, lb, X, He, Rh, XP, dHt, dHb, dR):
    """The hybrid fit's equivalent rigid rows (h_top, h_bottom [λ]) and power
    excess at the rows' ln Fm (``ChannelStiffnessModel.heights1``, kind
    "hybrid": per row linear in ln Fm on X, plus the pair correction bilinear
    on XP); ln Fm clamped to the nodes' range."""
    lo, hi = X[0], X[X.size - 1]
    lt = min(max(lt, lo), hi)
    lb = min(max(lb, lo), hi)
    i, f = _node_cell(lt, X)
    j, g = _node_cell(lb, X)
    ht = He[i] + f * (He[i + 1] - He[i])
    hb = He[j] + g * (He[j + 1] - He[j])
    ex = Rh[i] + f * (Rh[i + 1] - Rh[i]) + Rh[j] + g * (Rh[j + 1] - Rh[j])
    ht += _bil_nodes(lt, lb, XP, dHt)
    hb += _bil_nodes(lt, lb, XP, dHb)
    ex += _bil_nodes(lt, lb, XP, dR)
    return ht, hb, ex


@njit(cache=True)
def advance_one_stiff(x, y, th, St, Sb, Sct, Scb, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, prm, S_decay, S_mean, X, He,
                      Rh, XP, dHt, dHb, dR, rec):
    """One env, one control step of the stiffness mode (the single env's hot
    path; ``SwimmerPoseEnv._advance_py`` with ``S_cmd`` is the same in
    Python): per substep each row's material ln Fm lags toward its command
    (``S_decay``; the model read at the substep's mean, ``S_mean``), the
    equivalent rigid rows of the channel stiffness model, the rigid table's
    (U, V, Ω) there and P times (1 + excess), then the pose (``_move``).
    ``prm``: ``step_params``; ``rec`` as ``advance_one``.  Returns (x, y, θ,
    ln Fm_top, ln Fm_bottom, the last substep's mean ln Fm of each row, U, V,
    Ω means, E)."""
    n_sub = int(prm[0])
    dt = prm[1]
    kind, y_win, th_win, W = int(prm[5]), prm[6], prm[7], prm[8]
    m_hw, m_hl, m_rc, m_gap = prm[9], prm[10], prm[11], prm[12]
    walls = (prm[13], prm[14], prm[15], prm[16], prm[17], prm[18])
    sU = sV = sW = E = 0.0
    mt = St
    mb = Sb
    c, s = math.cos(th), math.sin(th)
    for j in range(n_sub):
        mt = Sct + (St - Sct) * S_mean
        mb = Scb + (Sb - Scb) * S_mean
        ht, hb, ex = _equivalent_rows(mt, mb, X, He, Rh, XP, dHt, dHb, dR)
        U, V, Om, P = _velocity(ht, hb, y, th, c, s, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W,
                                m_hw, m_hl, m_rc, m_gap)
        P = P * (1.0 + ex)
        x, y, th, c, s, code = _move(x, y, th, c, s, U, V, Om, dt, W, walls)
        St = Sct + (St - Sct) * S_decay
        Sb = Scb + (Sb - Scb) * S_decay
        sU += U
        sV += V
        sW += Om
        E += P * dt
        rec[j, 0] = code
        rec[j, 1] = x
        rec[j, 2] = y
        rec[j, 3] = th
    return x, y, _rem2pi(th), St, Sb, mt, mb, sU / n_sub, sV / n_sub, sW / n_sub, E


def stiffness_args(csm) -> tuple:
    """The hybrid channel stiffness model's nodes and tables in
    ``advance_one_stiff``'s order (X, He, Rh, XP, dHt, dHb, dR)."""
    if csm.kind != "hybrid":
        raise ValueError(f"the stiffness kernel reads a hybrid fit, not {csm.kind!r}")
    f = np.ascontiguousarray
    return (f(csm.lnFm_nodes, dtype=np.float64), f(csm.H_eff_nodes, dtype=np.float64),
            f(csm.rho_nodes, dtype=np.float64), f(csm.lnFm_pair, dtype=np.float64), f(csm.dH_top, dtype=np.float64),
            f(csm.dH_bottom, dtype=np.float64), f(csm.drho, dtype=np.float64))


def step_params(env) -> np.ndarray:
    """The scalars ``advance_one`` and ``step_batch`` take, from a ``SwimmerPoseEnv``
    (in the stiffness mode, of its model's rigid rows' table)."""
    a = model_args(getattr(env.model, "rigid", env.model))
    fl = env.flow
    return np.array([env.n_substeps, env.dt, 1.0 if env.switch_model == "lag" else 0.0, env._lag_decay,
                     env._rate_dH, a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15],
                     0.0 if fl is None else fl.u_c, 0.0 if fl is None else fl.B, 0.5 * env.W, env.r_contact,
                     0.5 * env.body_length, env.length], dtype=np.float64)


def task_params(env, max_episode_steps, d_ref, v_ref, om_ref, v_obs_max) -> np.ndarray:
    """The task's scalars ``step_batch`` and ``obs_rows`` take (TP_*), from a
    ``NavigateEnv`` or ``TransitEnv``; ``max_episode_steps`` None: no limit."""
    tp = np.zeros(N_TP)
    nav = hasattr(env, "hold_steps")
    fl = env.flow
    tp[TP_NAVIGATE] = 1.0 if nav else 0.0
    tp[TP_W_POWER], tp[TP_P_REF], tp[TP_W_SWITCH], tp[TP_H_MAX] = env.w_power, env._P_ref, env.w_switch, env.H_max
    tp[TP_W_PROGRESS], tp[TP_W_WALL], tp[TP_SUCCESS_BONUS] = env.w_progress, env.w_wall, env.success_bonus
    if nav:
        tp[TP_TOL], tp[TP_HOLD_STEPS], tp[TP_HOLD_BONUS], tp[TP_GAMMA] = (env.tolerance, env.hold_steps,
                                                                          env.hold_bonus, env.gamma)
    else:
        tp[TP_X_GOAL], tp[TP_CONTACT_PENALTY] = env.x_goal, env.contact_penalty
        tp[TP_TERMINATE_ON_CONTACT] = 1.0 if env.terminate_on_contact else 0.0
    tp[TP_MAX_STEPS] = -1.0 if max_episode_steps is None else float(max_episode_steps)
    tp[TP_STEP_BEATS] = env.step_beats
    tp[TP_OBSERVE_FLOW] = 1.0 if env.observe_flow else 0.0
    tp[TP_OBS_UC], tp[TP_OBS_FLOW_W] = (0.0, 1.0) if fl is None else (fl.u_c, fl.W)
    tp[TP_W], tp[TP_LENGTH], tp[TP_BODY_LENGTH] = env.W, env.length, env.body_length
    tp[TP_D_REF], tp[TP_V_REF], tp[TP_OM_REF], tp[TP_V_OBS_MAX] = d_ref, v_ref, om_ref, v_obs_max
    return tp


def model_args(model) -> tuple:
    """The surrogate model's tables and constants in the kernel's order."""
    F = np.ascontiguousarray(model._F)
    fa = model._fax
    f_lo = np.array([a.lo for a in fa])
    f_d = np.array([a.d for a in fa])
    f_n = np.array([a.n for a in fa], np.int64)
    if model.map is None:
        C = np.zeros((2, 2, 2, 2, 4))
        c_lo, c_d, c_n = np.zeros(4), np.ones(4), np.full(4, 2, np.int64)
        kind, y_win, th_win = KIND_FREE, 0.0, 0.0
        m = (0.0, 0.0, 0.0, 0.0)
    else:
        C = np.ascontiguousarray(model._C)
        ca = model._cax
        c_lo = np.array([a.lo for a in ca])
        c_d = np.array([a.d for a in ca])
        c_n = np.array([a.n for a in ca], np.int64)
        if model.full:
            kind, y_win, th_win = KIND_FULL, 0.0, 0.0
            m = (model._hw, model._hl, model._rc, model._gap)
        else:
            kind, y_win, th_win = KIND_WINDOW, model.y_win, model.th_win
            m = (0.0, 0.0, 0.0, 0.0)
    return (C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, model.W) + m


__all__ = ["advance_batch", "advance_one", "advance_one_stiff", "stiffness_args", "decode_continuous", "decode_discrete", "model_args", "obs_rows",
           "step_batch", "step_params", "task_params"]
