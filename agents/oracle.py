"""The optimal controller of the Reach task on the surrogate, by dynamic
programming on its known 1-D dynamics.

At surrogate fidelity with no background drift the Reach task is a
deterministic control problem over the state

    s = (x [λ], H [λ], H_cmd (the last commanded level), hold count k, steps left m)

and the env's own per-step reward (progress + power + switch + bonus, see
``flagenv.envs.reach.ReachEnv``; the hold bonus is the shaping γ Φ(s') − Φ(s)
on the hold count, with the env's ``gamma``).  ``SurrogateModel`` reproduces
the env's step (``SwimmerChannelEnv._advance`` and ``ReachEnv._reward``) in
vectorised numpy, bit for bit at the same inputs (tested against the env).

``ReachOracle`` runs backward induction over the time to go m = 0, 1, ...,
``max_episode_steps``, with V_0 = 0 and

    V_{m+1}(s) = max_a [ r(s, a) + (0 if s' ends the episode else V_m(s')) ],

on a grid in (x, H) -- every level of H_cmd and every hold count are
enumerated exactly; x and H are interpolated bilinearly.  The grid puts nodes
on the tolerance band's edges, and the hold states (k ≥ 1) live on a finer
grid over the band itself.  The values stop changing once the time to go
exceeds the longest useful episode (checked to ``converge_tol``), so only the
distinct V_m are stored.

The controller acts greedily on the exact model: at the env's actual state it
searches every action sequence over the next ``lookahead`` steps exactly on
the model (default 3) and adds the interpolated V of where each ends.  It is the
optimum of the env's undiscounted return up to the grid's interpolation
error, which the tests bound against brute-force enumeration of all action
sequences on small cases.  It is the reference of the normalised score;
every controller is compared with it on the same seeds.

It is not a strict upper bound: its return is the realised return of an
interpolated plan, and a controller can beat it on a seed by the
interpolation error.  ``agents.evaluate`` reports how often (``vs_oracle``).
Measured on the 50 held-out seeds of the main job (Reach-v0 defaults, PPO of
``scripts/main_job.py`` and the baselines): with the band grid at the former
nb = 41, PPO beat it on 3/50 seeds by up to 0.0018; at the default nb = 121,
on none.  A 2-4× finer oracle (nx = 801, nh = 161, nb = 241, lookahead 4),
never beaten there, returns up to 0.010 more per episode (0.002 on average,
on 25/50 seeds): that is the bound's measured slack, about 0.1% of the
return range R_oracle − R_random.

Scope: ``ReachEnv`` at ``fidelity="surrogate"``, a whole number of beats per
control step, ``drift_speed=0`` (a drift with a random phase is not known in
advance).  Continuous actions are optimised over ``n_actions`` evenly spaced
commands (a lower bound on the continuous optimum).  The oracle is planned on
the surrogate; run at another fidelity it is still the surrogate's plan
applied in closed loop to the other solver's states.
"""
from __future__ import annotations


import numpy as np


def _unwrap(env):
    return env.unwrapped if hasattr(env, "unwrapped") else env


class SurrogateModel:
    """Vectorised copy of the Reach env's step at surrogate fidelity."""

    def __init__(self, env, n_actions: int = 17):
        u = _unwrap(env)
        c = u.config
        if type(u).__name__ != "ReachEnv":
            raise ValueError(f"the oracle plans the Reach task only (got {type(u).__name__})")
        if c["drift_speed"] != 0.0:
            raise ValueError("the oracle needs drift_speed=0: a drift of random phase is not known in advance")
        if u.observe_phase:
            raise ValueError("the oracle needs a whole number of beats per control step (beats_per_step)")
        if not hasattr(u.backend, "rates_batch"):
            raise ValueError(f"the oracle plans on the surrogate; this env's backend is {u.fidelity!r} (make a "
                             "surrogate copy of the env to plan, then act on the other fidelity)")
        self.c = c
        self.backend = u.backend
        from flagenv.envs.backends import phase_key

        self.keys = [phase_key(j * u.dt, u.dt) for j in range(u.n_substeps)]
        self.dt = u.dt
        self.H_max = u.H_max
        self.x_lo, self.x_hi = u.x_lo, u.x_hi
        self.decay = u._lag_decay
        self.rate_dH = u._rate_dH
        self.P_ref = u._P_ref
        self.tol = c["tolerance"]
        self.hold_steps = u.hold_steps
        self.hold_bonus = u.hold_bonus
        self.gamma = u.gamma
        self.success_bonus = u.success_bonus
        self.stations = np.asarray(u.stations, dtype=float)
        self.discrete = c["action_type"] == "discrete"
        if self.discrete:
            self.levels = np.asarray(u._levels, dtype=float)
            self.actions = list(range(len(self.levels)))
        else:
            vals = np.linspace(-1.0, 1.0, int(n_actions))
            self.levels = 0.5 * (vals + 1.0) * self.H_max
            self.actions = [np.array([v], dtype=np.float32) for v in vals]
        # the command a continuous action decodes to (float32 rounding included)
        self.levels = np.asarray([u.decode_action(a) for a in self.actions], dtype=float)

    def hair_step(self, H, H_cmd):
        if self.c["switch_model"] == "lag":
            return H_cmd + (H - H_cmd) * self.decay
        d = H_cmd - H
        r = self.rate_dH
        return np.where(np.abs(d) <= r, H_cmd, H + np.copysign(r, d))

    def advance(self, x, H, H_cmd):
        """One control step from arrays x, H under command(s) H_cmd:
        returns (x', H', energy)."""
        x = np.array(x, dtype=float, copy=True)
        H = np.asarray(H, dtype=float)
        H_cmd = np.broadcast_to(np.asarray(H_cmd, dtype=float), np.broadcast(x, H).shape)
        x = np.broadcast_to(x, H_cmd.shape).copy()
        H = np.broadcast_to(H, H_cmd.shape).copy()
        E = np.zeros_like(x)
        for key in self.keys:
            H1 = self.hair_step(H, H_cmd)
            U, P = self.backend.rates_batch(0.5 * (H + H1), key)
            H = H1
            x = x + (U + 0.0) * self.dt
            E = E + P * self.dt
            np.clip(x, self.x_lo, self.x_hi, out=x)
        return x, H, E

    def base_reward(self, target, x0, x1, E, H_cmd_prev, H_cmd):
        """Progress + power + switch terms (the bonus depends on the hold count)."""
        c = self.c
        return (c["w_progress"] * (np.abs(target - x0) - np.abs(target - x1))
                - c["w_power"] * E / self.P_ref
                - c["w_switch"] * np.abs(H_cmd - H_cmd_prev) / self.H_max)

    def bonus(self, hold, hold1, done):
        """The env's hold bonus γ Φ(s') − Φ(s) (Φ = hold_bonus · hold count, 0 at
        success) plus the success bonus."""
        hb = self.hold_bonus
        return np.where(done, self.success_bonus, self.gamma * hb * hold1) - hb * hold

    def step(self, target, x, H, H_cmd_prev, hold, H_cmd):
        """Full step: returns (x', H', reward, hold', terminated)."""
        x1, H1, E = self.advance(x, H, H_cmd)
        r = self.base_reward(target, x, x1, E, H_cmd_prev, H_cmd)
        inside = np.abs(x1 - target) <= self.tol
        hold = np.asarray(hold)
        hold1 = np.where(inside, hold + 1, 0)
        done = hold1 >= self.hold_steps
        r = r + self.bonus(hold, hold1, done)
        return x1, H1, r, hold1, done


def _interp_index(grid, q):
    """Indices i and weights f such that q ≈ (1-f) grid[i] + f grid[i+1] (clamped)."""
    i = np.searchsorted(grid, q, side="right") - 1
    i = np.clip(i, 0, len(grid) - 2)
    f = (q - grid[i]) / (grid[i + 1] - grid[i])
    return i, np.clip(f, 0.0, 1.0)


class _TargetPlan:
    """Backward induction for one target station."""

    def __init__(self, model: SurrogateModel, target: float, horizon: int, nx: int, nh: int, nb: int,
                 converge_tol: float):
        m = model
        self.model, self.target = m, float(target)
        lo, hi = m.x_lo, m.x_hi
        tol = m.tol
        b_lo, b_hi = max(lo, target - tol), min(hi, target + tol)
        self.band = np.linspace(b_lo, b_hi, nb)
        self.xf = np.unique(np.concatenate([np.linspace(lo, hi, nx), self.band[[0, -1]]]))
        self.hg = np.linspace(0.0, m.H_max, nh)
        na = len(m.levels)
        K = m.hold_steps
        self.na, self.K, self.nh = na, K, nh
        # transitions from the full grid (k = 0) and from the band grid (k >= 1)
        self.trans = {}
        for name, xs in (("full", self.xf), ("band", self.band)):
            X, Hh = np.meshgrid(xs, self.hg, indexing="xy")  # shape (nh, nx)
            per_a = []
            for a in range(na):
                x1, H1, E = m.advance(X, Hh, m.levels[a])
                prog_pow = (m.c["w_progress"] * (np.abs(target - X) - np.abs(target - x1))
                            - m.c["w_power"] * E / m.P_ref)
                inside = np.abs(x1 - target) <= tol
                per_a.append(self._links(x1, H1, prog_pow, inside, a))
            self.trans[name] = per_a
        # V0[c, ih, ix] (k = 0, full grid), Vb[k-1, c, ih, ib] (k = 1..K-1, band grid)
        self.values = []  # V_m for m = 0, 1, ... until converged
        V0 = np.zeros((na, nh, len(self.xf)))
        Vb = np.zeros((max(K - 1, 0), na, nh, len(self.band)))
        self.values.append((V0, Vb))
        self.converged_at = None
        for mm in range(1, horizon + 1):
            V0n, Vbn = self._backup(V0, Vb)
            delta = max(np.max(np.abs(V0n - V0)), np.max(np.abs(Vbn - Vb)) if Vb.size else 0.0)
            V0, Vb = V0n, Vbn
            self.values.append((V0.astype(np.float32), Vb.astype(np.float32)))
            if delta < converge_tol:
                self.converged_at = mm
                break

    def _links(self, x1, H1, prog_pow, inside, a):
        ih, fh = _interp_index(self.hg, H1)
        ixf, fxf = _interp_index(self.xf, x1)
        ixb, fxb = _interp_index(self.band, x1)
        return dict(ih=ih, fh=fh, ixf=ixf, fxf=fxf, ixb=ixb, fxb=fxb, rpp=prog_pow, inside=inside, a=a)

    @staticmethod
    def _bilinear(V2, ih, fh, ix, fx):
        """V2[ih, ix] bilinearly interpolated (V2 is (nh, nx))."""
        return ((1 - fh) * ((1 - fx) * V2[ih, ix] + fx * V2[ih, ix + 1])
                + fh * ((1 - fx) * V2[ih + 1, ix] + fx * V2[ih + 1, ix + 1]))

    def _cont(self, L, k, V0, Vb):
        """Reward bonus + continuation value after action L['a'] from hold count k."""
        m = self.model
        a = L["a"]
        k1 = k + 1
        out_val = m.bonus(k, 0, False) + self._bilinear(V0[a], L["ih"], L["fh"], L["ixf"], L["fxf"])
        if k1 >= self.K:
            in_val = np.full_like(out_val, m.bonus(k, k1, True))
        else:
            in_val = m.bonus(k, k1, False) + self._bilinear(Vb[k1 - 1, a], L["ih"], L["fh"], L["ixb"], L["fxb"])
        return np.where(L["inside"], in_val, out_val)

    def _backup(self, V0, Vb):
        m = self.model
        lv = m.levels
        sw = m.c["w_switch"] / m.H_max
        V0n = np.full_like(V0, -np.inf)
        Vbn = np.full_like(Vb, -np.inf)
        for a in range(self.na):
            Lf = self.trans["full"][a]
            q0 = Lf["rpp"] + self._cont(Lf, 0, V0, Vb)  # (nh, nx), independent of the previous command
            for c in range(self.na):
                np.maximum(V0n[c], q0 - sw * abs(lv[a] - lv[c]), out=V0n[c])
            if Vb.size:
                Lb = self.trans["band"][a]
                for k in range(1, self.K):
                    qk = Lb["rpp"] + self._cont(Lb, k, V0, Vb)
                    for c in range(self.na):
                        np.maximum(Vbn[k - 1, c], qk - sw * abs(lv[a] - lv[c]), out=Vbn[k - 1, c])
        return V0n, Vbn

    def value(self, steps_left, x, H, c, k):
        """Interpolated V_{steps_left} at the states (arrays x, H; ints c, k arrays)."""
        if steps_left <= 0:
            return np.zeros(np.shape(x))
        V0, Vb = self.values[min(steps_left, len(self.values) - 1)]
        x = np.atleast_1d(np.asarray(x, dtype=float))
        H = np.atleast_1d(np.asarray(H, dtype=float))
        c = np.broadcast_to(np.asarray(c), x.shape)
        k = np.minimum(np.broadcast_to(np.asarray(k), x.shape), self.K - 1)  # k = K has ended the episode
        ih, fh = _interp_index(self.hg, H)
        out = np.empty_like(x)
        z = k == 0
        if np.any(z):
            ix, fx = _interp_index(self.xf, x[z])
            V = V0[c[z]]
            out[z] = self._bilinear_batch(V, ih[z], fh[z], ix, fx)
        if np.any(~z):
            ix, fx = _interp_index(self.band, x[~z])
            V = Vb[k[~z] - 1, c[~z]]
            out[~z] = self._bilinear_batch(V, ih[~z], fh[~z], ix, fx)
        return out

    @staticmethod
    def _bilinear_batch(V, ih, fh, ix, fx):
        r = np.arange(len(ih))
        return ((1 - fh) * ((1 - fx) * V[r, ih, ix] + fx * V[r, ih, ix + 1])
                + fh * ((1 - fx) * V[r, ih + 1, ix] + fx * V[r, ih + 1, ix + 1]))


class ReachOracle:
    """Dynamic-programming controller of a Reach env (see the module doc).

    ``oracle = ReachOracle(env)``; then per episode ``oracle.reset()`` and, each
    step, ``action = oracle.act(env)`` (it reads the env's true state: x, H,
    H_cmd, the hold count and the step count).  Plans are made lazily per
    target station and cached.
    """

    name = "oracle"

    def __init__(self, env, *, nx: int = 401, nh: int = 41, nb: int = 121, n_actions: int = 17,
                 lookahead: int = 3, converge_tol: float = 1e-7, horizon: int | None = None):
        u = _unwrap(env)
        self.model = SurrogateModel(env, n_actions=n_actions)
        if horizon is None:
            spec = getattr(env, "spec", None) or getattr(u, "spec", None)
            horizon = getattr(spec, "max_episode_steps", None) if spec is not None else None
            if horizon is None:
                raise ValueError("the env has no max_episode_steps; pass horizon=")
        self.horizon = int(horizon)
        self.grid = dict(nx=nx, nh=nh, nb=nb, converge_tol=converge_tol)
        self.lookahead = int(lookahead)
        if not 1 <= self.lookahead <= 4:
            raise ValueError("lookahead must be 1..4 (the exact search grows as n_actions**lookahead)")
        self.plans: dict = {}

    def plan(self, target: float) -> _TargetPlan:
        key = round(float(target), 12)
        p = self.plans.get(key)
        if p is None:
            p = _TargetPlan(self.model, target, self.horizon, **self.grid)
            self.plans[key] = p
        return p

    def reset(self, seed=None):
        pass

    def _level_index(self, H_cmd):
        return int(np.argmin(np.abs(self.model.levels - H_cmd)))

    def q_values(self, target, x, H, H_cmd, hold, steps_left):
        """Per first action: the exact rewards of the best continuation over the
        next ``lookahead`` steps (all action sequences enumerated) plus the
        interpolated value of where it ends."""
        m = self.model
        p = self.plan(target)
        na = len(m.levels)
        L = max(1, min(self.lookahead, steps_left))
        n = na ** L
        seq = np.array(np.unravel_index(np.arange(n), (na,) * L)).T  # (n, L), first action varies slowest
        xs, Hs = np.full(n, float(x)), np.full(n, float(H))
        cs, ks = np.full(n, float(H_cmd)), np.full(n, int(hold))
        ci = np.zeros(n, dtype=np.int64)
        done = np.zeros(n, dtype=bool)
        R = np.zeros(n)
        for t in range(L):
            cmd = m.levels[seq[:, t]]
            x1, H1, r, k1, d = m.step(target, xs, Hs, cs, ks, cmd)
            live = ~done
            R += np.where(live, r, 0.0)
            xs, Hs = np.where(live, x1, xs), np.where(live, H1, Hs)
            cs, ks = np.where(live, cmd, cs), np.where(live, k1, ks)
            ci = np.where(live, seq[:, t], ci)
            done |= d
        v = p.value(steps_left - L, xs, Hs, ci, ks)
        q = R + np.where(done, 0.0, v)
        return q.reshape(na, -1).max(axis=1)

    def act(self, env, obs=None):
        u = _unwrap(env)
        steps_left = self.horizon - u.n_steps
        q = self.q_values(u.target, u.x, u.H, u.H_cmd, u.hold_count, steps_left)
        return self.model.actions[int(np.argmax(q))]

    def predicted_return(self, env) -> float:
        """The plan's value of the env's current state (before acting)."""
        u = _unwrap(env)
        steps_left = self.horizon - u.n_steps
        return float(np.max(self.q_values(u.target, u.x, u.H, u.H_cmd, u.hold_count, steps_left)))


def brute_force_best(model: SurrogateModel, target, x0, H0, H_cmd0, hold0, horizon: int):
    """Best undiscounted return over every action sequence of length ``horizon``
    (an episode ends at success).  Returns (best return, best sequence)."""
    na = len(model.levels)
    n = na ** horizon
    if n > 2_000_000:
        raise ValueError(f"{na}^{horizon} sequences is too many to enumerate")
    seq = np.array(np.unravel_index(np.arange(n), (na,) * horizon)).T  # (n, horizon)
    x = np.full(n, float(x0))
    H = np.full(n, float(H0))
    c = np.full(n, float(H_cmd0))
    k = np.full(n, int(hold0))
    done = np.zeros(n, dtype=bool)
    R = np.zeros(n)
    for t in range(horizon):
        cmd = model.levels[seq[:, t]]
        x1, H1, r, k1, d = model.step(target, x, H, c, k, cmd)
        live = ~done
        R = R + np.where(live, r, 0.0)
        x, H, c, k = np.where(live, x1, x), np.where(live, H1, H), np.where(live, cmd, c), np.where(live, k1, k)
        done = done | d
    i = int(np.argmax(R))
    return float(R[i]), seq[i]


__all__ = ["SurrogateModel", "ReachOracle", "brute_force_best"]
