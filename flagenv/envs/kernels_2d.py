"""A numba kernel for the batched 2-D step (``vector_2d``): the single env's
``SwimmerPoseEnv._advance`` arithmetic (per-row lag or rate limit, the
surrogate's multilinear velocities with the same folding and clamping as
``steer_model.SurrogateModel.velocity``, exact arcs, Poiseuille flow, hard
contact), one loop over envs and substeps, compiled once (``cache=True``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_FREE, KIND_WINDOW, KIND_FULL = 0, 1, 2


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


@njit(cache=True)
def _velocity(ht, hb, y, th, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap,
              out):
    # fold: the pose rotated by π when it points backwards
    t = _rem2pi(th)
    yf = y
    if math.cos(t) < 0.0:
        yf = -y
        t = t - math.pi if t > 0 else t + math.pi
    if kind == KIND_FULL or (kind == KIND_WINDOW and abs(yf) <= y_win and abs(t) <= th_win):
        if kind == KIND_FULL:
            ym = m_hw - m_hl * abs(math.sin(t)) - m_rc * math.cos(t) - m_gap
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
        for k in range(4):
            out[k] = 0.0
        for a in range(2):
            wa = f0 if a else 1.0 - f0
            for b in range(2):
                wb = wa * (f1 if b else 1.0 - f1)
                for c in range(2):
                    wc = wb * (f2 if c else 1.0 - f2)
                    for d in range(2):
                        w = wc * (f3 if d else 1.0 - f3)
                        for k in range(4):
                            out[k] += w * C[i0 + a, i1 + b, i2 + c, i3 + d, k]
        return True
    i0, f0 = _cell((ht - f_lo[0]) / f_d[0], f_n[0])
    i1, f1 = _cell((hb - f_lo[1]) / f_d[1], f_n[1])
    for k in range(4):
        out[k] = ((1 - f0) * (1 - f1) * F[i0, i1, k] + (1 - f0) * f1 * F[i0, i1 + 1, k]
                  + f0 * (1 - f1) * F[i0 + 1, i1, k] + f0 * f1 * F[i0 + 1, i1 + 1, k])
    return False


@njit(cache=True)
def advance_batch(x, y, th, Ht, Hb, ct, cb, n_sub, dt, lag, decay, rate_dH, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n,
                  kind, y_win, th_win, W, m_hw, m_hl, m_rc, m_gap, flow_uc, flow_B, hw, r, hl, ell):
    """Advance every env by one control step, in place on x, y, th, Ht, Hb.
    Returns (U, V, Ω means over the substeps, energy E [μλ²/T], contacts,
    side-wall hit, end-stop hit)."""
    n = x.size
    U_m = np.zeros(n)
    V_m = np.zeros(n)
    W_m = np.zeros(n)
    E = np.zeros(n)
    ncon = np.zeros(n, np.int64)
    side = np.zeros(n, np.bool_)
    end = np.zeros(n, np.bool_)
    v = np.zeros(4)
    for i in range(n):
        xi, yi, ti, h1, h2 = x[i], y[i], th[i], Ht[i], Hb[i]
        for _ in range(n_sub):
            if lag:
                g1 = ct[i] + (h1 - ct[i]) * decay
                g2 = cb[i] + (h2 - cb[i]) * decay
            else:
                d1 = ct[i] - h1
                g1 = ct[i] if abs(d1) <= rate_dH else h1 + math.copysign(rate_dH, d1)
                d2 = cb[i] - h2
                g2 = cb[i] if abs(d2) <= rate_dH else h2 + math.copysign(rate_dH, d2)
            _velocity(0.5 * (h1 + g1), 0.5 * (h2 + g2), yi, ti, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win,
                      th_win, W, m_hw, m_hl, m_rc, m_gap, v)
            h1, h2 = g1, g2
            U, V, Om, P = v[0], v[1], v[2], v[3]
            U_m[i] += U
            V_m[i] += V
            W_m[i] += Om
            E[i] += P * dt
            uf = 0.0
            wf = 0.0
            if flow_uc != 0.0:
                s_ = 2.0 * yi / W
                gam = -8.0 * flow_uc * yi / (W * W)
                uf = flow_uc * (1.0 - s_ * s_)
                wf = -0.5 * gam * (1.0 - flow_B * math.cos(2.0 * ti))
            k = Om + wf
            a = k * dt
            if abs(a) > 1e-9:
                sa, ca = math.sin(a), math.cos(a)
                bx = (U * sa - V * (1.0 - ca)) / k
                by = (U * (1.0 - ca) + V * sa) / k
            else:
                bx = (U - 0.5 * V * a) * dt
                by = (V + 0.5 * U * a) * dt
            c, s = math.cos(ti), math.sin(ti)
            xi += c * bx - s * by + uf * dt
            yi += s * bx + c * by
            ti += a
            cab, sab = abs(math.cos(ti)), abs(math.sin(ti))
            lim = hw - (hl * sab + r * cab)
            ex = hl * cab + r * sab
            if yi > lim:
                yi = lim
                side[i] = True
                ncon[i] += 1
            elif yi < -lim:
                yi = -lim
                side[i] = True
                ncon[i] += 1
            if xi < ex:
                xi = ex
                end[i] = True
                ncon[i] += 1
            elif xi > ell - ex:
                xi = ell - ex
                end[i] = True
                ncon[i] += 1
        x[i], y[i], th[i], Ht[i], Hb[i] = xi, yi, _rem2pi(ti), h1, h2
        U_m[i] /= n_sub
        V_m[i] /= n_sub
        W_m[i] /= n_sub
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
    v = np.zeros(4)
    sU = sV = sW = E = 0.0
    h1, h2 = Ht, Hb
    for j in range(n_sub):
        if lag:
            g1 = ct + (h1 - ct) * decay
            g2 = cb + (h2 - cb) * decay
        else:
            d1 = ct - h1
            g1 = ct if abs(d1) <= rate_dH else h1 + math.copysign(rate_dH, d1)
            d2 = cb - h2
            g2 = cb if abs(d2) <= rate_dH else h2 + math.copysign(rate_dH, d2)
        _velocity(0.5 * (h1 + g1), 0.5 * (h2 + g2), y, th, C, c_lo, c_d, c_n, F, f_lo, f_d, f_n, kind, y_win,
                  th_win, W, m_hw, m_hl, m_rc, m_gap, v)
        h1, h2 = g1, g2
        U, V, Om, P = v[0], v[1], v[2], v[3]
        sU += U
        sV += V
        sW += Om
        E += P * dt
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
        c, s = math.cos(th), math.sin(th)
        x += c * bx - s * by + uf * dt
        y += s * bx + c * by
        th += a
        cab, sab = abs(math.cos(th)), abs(math.sin(th))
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
        rec[j, 0] = code
        rec[j, 1] = x
        rec[j, 2] = y
        rec[j, 3] = th
    return x, y, _rem2pi(th), h1, h2, sU / n_sub, sV / n_sub, sW / n_sub, E


@njit(cache=True)
def obs_batch(out, x, y, th, tx, ty, vU, vV, vW, Ht, Hb, ct, cb, W, H_max, d_ref, v_ref, om_ref):
    """The first 12 observation columns (``SwimmerPoseEnv._obs``) into ``out`` (n, ≥ 12) float32."""
    for i in range(x.size):
        c, s = math.cos(th[i]), math.sin(th[i])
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


def step_params(env) -> np.ndarray:
    """The scalars ``advance_one`` takes, from a ``SwimmerPoseEnv``."""
    a = model_args(env.model)
    fl = env.flow
    return np.array([env.n_substeps, env.dt, 1.0 if env.switch_model == "lag" else 0.0, env._lag_decay,
                     env._rate_dH, a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15],
                     0.0 if fl is None else fl.u_c, 0.0 if fl is None else fl.B, 0.5 * env.W, env.r_contact,
                     0.5 * env.body_length, env.length], dtype=np.float64)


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


__all__ = ["advance_batch", "advance_one", "obs_batch", "model_args", "step_params"]
