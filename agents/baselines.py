"""Hand-written controllers for the flagenv tasks.

Every controller has the same small interface as the trained agents and the
oracle (``agents.evaluate`` runs them all through one loop):

    ctrl.reset(seed)            # at the start of an episode
    action = ctrl.act(env, obs) # env is the (wrapped) gymnasium env

They read only the observation, except where documented.  Observation
entry 0 is (target − x) / D_REF (D_REF = 0.25 λ), so its sign says on which side the
target lies; +x is the wave direction, reached with the hairs extended.

* ``BangBang`` -- extend the hairs fully when the target lies in +x beyond
  the dead band, retract them fully when it lies in −x beyond it; inside the
  dead band command the hover level (the command whose steady swimming speed
  is closest to zero), and keep it until the error leaves a wider release band
  (hysteresis, so the command does not chatter at the band edge).
* ``FixedGait`` -- a constant command (``level``), or a periodic gait cycling
  through a list of commands (``pattern``, one entry per control step).
* ``RandomPolicy`` -- uniform samples of the action space, seeded.
* ``QuasiStaticBangBang`` -- action modes "stiffness" and "both": the
  bang-bang logic above on the commands' *steady* velocities from the
  quasi-static model (the (H, Fm) table read at the material's Fm), i.e. it
  switches as if the hairs answered a new rigidity at once; it ignores the
  hair memory.  ``flex_baselines`` lists the stiffness modes' baselines.
* ``Relay`` -- the strong heuristic of Reach and the stiffness modes: the
  bang-bang's switching (dead band, hysteresis) with a braking stage.
  Farther than ``near`` from the target it commands the fastest gait
  toward it, nearer the gait whose steady speed is closest to half of that
  (height mode: H = 3/32 λ at +0.018 λ/T, 1/32 λ at −0.017 λ/T), and the
  hover gait inside the dead band.  The gaits come from the steady
  velocities (height mode: the backend's cycle averages; stiffness modes:
  the quasi-static table, as ``QuasiStaticBangBang``); the switching reads
  only obs[0] and, with ``lead`` [T], obs[1] (it switches on the error
  predicted ``lead`` beats ahead at the last step's velocity: the stiffness
  relay of ``flex_baselines``, whose slow gaits barely move).
"""
from __future__ import annotations

import numpy as np

from flagenv.envs.base import D_REF, V_REF


def _unwrap(env):
    return env.unwrapped if hasattr(env, "unwrapped") else env


def command_to_action(env, H_cmd: float):
    """The action commanding the height closest to ``H_cmd`` [λ]."""
    u = _unwrap(env)
    space = u.action_space
    if hasattr(space, "n"):
        levels = np.asarray(u._levels if hasattr(u, "_levels") else
                            [u.H_max * i / (space.n - 1) for i in range(space.n)])
        return int(np.argmin(np.abs(levels - H_cmd)))
    v = 2.0 * float(np.clip(H_cmd / u.H_max, 0.0, 1.0)) - 1.0
    return np.array([v], dtype=np.float32)


def hover_command(env) -> float:
    """The available command [λ] whose cycle-averaged velocity is closest to zero
    (for continuous actions: the zero of U(H) on the backend, by bisection)."""
    u = _unwrap(env)
    space = u.action_space
    b = u.backend
    if hasattr(space, "n"):
        levels = [u.H_max * i / (space.n - 1) for i in range(space.n)]
        return float(min(levels, key=lambda h: abs(b.cycle_average(h)[0])))
    lo, hi = 0.0, u.H_max
    if b.cycle_average(lo)[0] * b.cycle_average(hi)[0] > 0:
        return float(min((lo, hi), key=lambda h: abs(b.cycle_average(h)[0])))
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if (b.cycle_average(mid)[0] > 0) == (b.cycle_average(hi)[0] > 0):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


class BangBang:
    """Bang-bang with a dead band and hysteresis (see the module doc).

    ``dead_band`` and ``release`` are distances [λ] from the target; the
    defaults are the env's tolerance scaled by 0.5 and 1.0.  ``hover=False``
    keeps the last full command inside the dead band instead (pure relay
    with hysteresis)."""

    name = "bang-bang"

    def __init__(self, env, dead_band: float | None = None, release: float | None = None, hover: bool = True):
        u = _unwrap(env)
        tol = u.config["tolerance"]
        self.dead_band = 0.5 * tol if dead_band is None else float(dead_band)
        self.release = max(self.dead_band, tol if release is None else float(release))
        self.hover = bool(hover)
        self.H_hover = hover_command(env)
        self.H_max = u.H_max
        self.reset()

    def reset(self, seed=None):
        self.mode = None  # "extend", "retract" or "hold"

    def update_mode(self, obs) -> str:
        """The switching rule on the distance to the target, obs[0] · D_REF
        [λ]: extend ahead, retract behind, hold within the dead band (with
        ``hover``) until the error exceeds ``release``."""
        err = float(obs[0]) * D_REF  # target − x [λ]
        if self.mode == "hold":
            if abs(err) > self.release:
                self.mode = "extend" if err > 0 else "retract"
        elif abs(err) <= self.dead_band and self.hover:
            self.mode = "hold"
        elif err > self.dead_band:
            self.mode = "extend"
        elif err < -self.dead_band:
            self.mode = "retract"
        elif self.mode is None:
            self.mode = "extend" if err > 0 else "retract"
        return self.mode

    def act(self, env, obs):
        self.update_mode(obs)
        H = {"extend": self.H_max, "retract": 0.0, "hold": self.H_hover}[self.mode]
        return command_to_action(env, H)


class FixedGait:
    """A constant command ``level`` [λ], or a periodic ``pattern`` of commands."""

    def __init__(self, env, level: float | None = None, pattern=None, name: str | None = None):
        if (level is None) == (pattern is None):
            raise ValueError("give exactly one of level= or pattern=")
        self.pattern = [float(level)] if level is not None else [float(h) for h in pattern]
        if not self.pattern:
            raise ValueError("pattern= must not be empty")
        self.name = name or ("fixed-H%.4g" % self.pattern[0] if len(self.pattern) == 1 else "gait")
        self.reset()

    def reset(self, seed=None):
        self.k = 0

    def act(self, env, obs):
        H = self.pattern[self.k % len(self.pattern)]
        self.k += 1
        return command_to_action(env, H)


class RandomPolicy:
    """Uniform random actions from a generator seeded per episode."""

    name = "random"

    def __init__(self, env):
        self.space = _unwrap(env).action_space
        self.reset(0)

    def reset(self, seed=None):
        self.space.seed(None if seed is None else int(seed) + 7919)

    def act(self, env, obs):
        return self.space.sample()


def candidate_actions(env, n_actions: int = 5) -> list:
    """Every discrete action of the stiffness modes' space, or ``n_actions``
    evenly spaced values per commanded quantity of a Box space."""
    import itertools

    space = _unwrap(env).action_space
    if hasattr(space, "n"):
        return list(range(space.n))
    if hasattr(space, "nvec"):
        return [np.array(ij, dtype=space.dtype) for ij in itertools.product(*(range(int(n)) for n in space.nvec))]
    vals = np.linspace(-1.0, 1.0, int(n_actions))
    return [np.array(v, dtype=np.float32) for v in itertools.product(vals, repeat=space.shape[0])]


def steady_cycle(env, action) -> tuple:
    """(U [λ/T], power [the backend's units]) of the settled gait under the
    command of ``action`` in the stiffness modes, from the quasi-static
    model (the env's (H, Fm) table at the material's Fm, fixed material; the
    smooth flagellum or the rigid table below the map's heights)."""
    import math

    u = _unwrap(env)
    b = u.backend
    if not hasattr(b, "table") or not hasattr(b, "hair"):
        raise ValueError(f"steady velocities come from the (H, Fm) table of fidelity 'transient' or 'quasistatic'; "
                         f"this env runs {u.fidelity!r} (design the baseline on a quasistatic copy)")
    H, S = u.decode_action(action)
    lnFm = u._lnFm(H, S)
    if not H > 0 or not b.H_range[0] <= H <= b.H_range[1]:
        if H > 0:
            U, P = b.cycle_average(H)
        else:
            c = b._rigid.cycle(H=0.0)
            U, P = c["U"], c["power"]
        return float(U), float(P)
    Fm = math.exp(max(lnFm, b.hair.lnFm_lo))
    c = b.table.cycle(H=H, Fm=Fm)
    return float(c["U"]), float(c["power"])


def steady_velocity(env, action) -> float:
    """The settled gait's cycle-averaged velocity [λ/T] under ``action``
    (``steady_cycle``)."""
    return steady_cycle(env, action)[0]


class QuasiStaticBangBang(BangBang):
    """``BangBang`` in the stiffness modes, on the quasi-static steady
    velocities: the fastest +x command ("extend"), the fastest −x command
    ("retract") and the command whose steady velocity is closest to zero
    ("hold").  It reads only the observation; ``env`` (a transient or
    quasistatic env) is used once, to tabulate the steady velocities."""

    name = "qs-bang-bang"

    def __init__(self, env, dead_band: float | None = None, release: float | None = None, hover: bool = True,
                 n_actions: int = 5):
        u = _unwrap(env)
        tol = u.config["tolerance"]
        self.dead_band = 0.5 * tol if dead_band is None else float(dead_band)
        self.release = max(self.dead_band, tol if release is None else float(release))
        self.hover = bool(hover)
        acts = candidate_actions(env, n_actions)
        U = np.array([steady_velocity(env, a) for a in acts])
        self.U = U
        self.commands = {"extend": acts[int(np.argmax(U))], "retract": acts[int(np.argmin(U))],
                         "hold": acts[int(np.argmin(np.abs(U)))]}
        self.U_hold = float(U[int(np.argmin(np.abs(U)))])
        self.reset()

    def act(self, env, obs):
        a = self.commands[self.update_mode(obs)]
        return a.copy() if isinstance(a, np.ndarray) else a


class Relay(BangBang):
    """Three-stage relay: fast, braking within ``near`` [λ], hover (module docstring)."""

    name = "relay"

    def __init__(self, env, near: float = 0.2, lead: float = 0.0, dead_band: float | None = None,
                 release: float | None = None, n_actions: int = 5):
        u = _unwrap(env)
        self.lead = float(lead)  # [T] the switching acts on the error predicted lead beats ahead
        tol = u.config["tolerance"]
        self.dead_band = 0.5 * tol if dead_band is None else float(dead_band)
        self.release = max(self.dead_band, tol if release is None else float(release))
        self.hover = True
        self.near = float(near)  # [λ]
        if getattr(u, "_flex", False):
            acts = candidate_actions(env, n_actions)
            U = np.array([steady_velocity(env, a) for a in acts])
        else:
            space = u.action_space
            levels = (np.asarray(u._levels) if hasattr(space, "n") else np.linspace(0.0, u.H_max, n_actions))
            acts = [command_to_action(env, h) for h in levels]
            U = np.array([u.backend.cycle_average(float(h))[0] for h in levels])  # [λ/T] steady speeds
        fast_p, fast_m = int(np.argmax(U)), int(np.argmin(U))
        pos, neg = np.flatnonzero(U > 0), np.flatnonzero(U < 0)
        slow_p = int(pos[np.argmin(np.abs(U[pos] - 0.5 * U[fast_p]))]) if pos.size else fast_p
        slow_m = int(neg[np.argmin(np.abs(U[neg] - 0.5 * U[fast_m]))]) if neg.size else fast_m
        self.U = U
        self.commands = {"extend": acts[fast_p], "retract": acts[fast_m], "hold": acts[int(np.argmin(np.abs(U)))],
                         "extend-slow": acts[slow_p], "retract-slow": acts[slow_m]}
        self.reset()

    def act(self, env, obs):
        if self.lead:  # the error lead beats ahead at the last step's velocity obs[1]·V_REF [λ/T]
            obs = np.array(obs, dtype=np.float64, copy=True)
            obs[0] -= self.lead * float(obs[1]) * V_REF / D_REF
        m = self.update_mode(obs)
        if m != "hold" and abs(float(obs[0]) * D_REF) <= self.near:
            m += "-slow"
        a = self.commands[m]
        return a.copy() if isinstance(a, np.ndarray) else a


def flex_baselines(env) -> dict:
    """The baselines of the stiffness modes, by name: the quasi-static
    bang-bang and random (``env``: a transient or quasistatic env)."""
    # the relay's braking stage and lead, chosen per mode on the training seeds 0-19 (transient model): in
    # stiffness mode the slow gaits barely move (the hairs' memory), so it brakes by predicting instead
    u = _unwrap(env)
    relay = Relay(env, near=0.0, lead=8.0) if u.config["action_mode"] == "stiffness" else Relay(env, near=0.2)
    return {"qs-bang-bang": QuasiStaticBangBang(env), "relay": relay, "random": RandomPolicy(env)}


def default_baselines(env) -> dict:
    """The baselines ``agents.evaluate`` compares against, by name."""
    u = _unwrap(env)
    return {
        "relay": Relay(env),
        "bang-bang": BangBang(env),
        "retracted": FixedGait(env, level=0.0, name="retracted"),
        "extended": FixedGait(env, level=u.H_max, name="extended"),
        "hover": FixedGait(env, level=hover_command(env), name="hover"),
        "random": RandomPolicy(env),
    }


__all__ = ["BangBang", "FixedGait", "RandomPolicy", "default_baselines", "hover_command", "command_to_action",
           "QuasiStaticBangBang", "Relay", "flex_baselines", "steady_velocity", "steady_cycle", "candidate_actions"]
