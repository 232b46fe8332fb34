"""Figures of training and evaluation (matplotlib, Agg backend; no display).

* ``learning_curve`` -- training-episode returns from the Monitor logs
  (raw and a moving mean) against timesteps, with the EvalCallback means
  (± std) and, optionally, horizontal lines for the oracle, bang-bang and
  random returns;
* ``trajectories`` -- x(t) of a few episodes per controller, each line
  shaded by the hair height H/H_max and outlined in its episode's colour,
  with the tolerance band around its target in the same colour;
* ``return_bars`` -- mean return ± 95% CI per controller (one group per
  fidelity when several are given);
* ``rollout_gif`` -- one episode rendered through the env's ``rgb_array``
  mode.
"""
from __future__ import annotations

import glob
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_monitor(run_dir) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative timesteps at episode end, episode return) over all
    Monitor files of a run, ordered by wall time."""
    rows = []
    for f in glob.glob(str(Path(run_dir) / "monitor" / "*.monitor.csv")):
        with open(f) as fh:
            lines = fh.read().splitlines()[2:]  # the JSON header and the column names
        for ln in lines:
            r, l, t = ln.split(",")[:3]
            rows.append((float(t), float(r), int(l)))
    if not rows:
        return np.zeros(0), np.zeros(0)
    rows.sort()
    t, r, l = map(np.asarray, zip(*rows))
    return np.cumsum(l), r


def learning_curve(run_dir, path, reference: dict | None = None, window: int = 50):
    plt = _plt()
    steps, R = read_monitor(run_dir)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    if len(R):
        ax.plot(steps, R, ".", ms=2, alpha=0.25, color="C0", label="training episodes")
        w = min(window, len(R))
        mov = np.convolve(R, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1:], mov, color="C0", lw=1.5, label=f"moving mean ({w})")
    ev = Path(run_dir) / "eval" / "evaluations.npz"
    if ev.exists():
        d = np.load(ev)
        m, s = d["results"].mean(1), d["results"].std(1)
        ax.errorbar(d["timesteps"], m, yerr=s, fmt="o-", color="C1", ms=3, capsize=2, label="EvalCallback (±std)")
    for i, (name, val) in enumerate((reference or {}).items()):
        ax.axhline(val, ls="--", lw=1, color=f"C{i + 2}", label=name)
    ax.set_xlabel("timesteps")
    ax.set_ylabel("episode return")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("learning curve")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# one colour per episode of a panel, for its target band, the outline of its
# x(t) line and its end marker; none is blue or red, which the line's own
# colour (the hair height, coolwarm) uses
EPISODE_COLOURS = ("#1b9e77", "#e6ab02", "#333333", "#a6761d")


def trajectories(episodes: dict, path, H_max: float = 0.125, tolerance: float = 0.05, n: int = 3,
                 colour_label: str = "hair height H / H_max"):
    """``episodes``: controller name -> list of episodes with a ``trajectory``
    (from ``agents.evaluate.rollout(..., record=True)``).  One panel per
    controller; each x(t) line is coloured by the hair height H/H_max at that
    step (blue retracted: swims −x; red extended: swims +x) and outlined in
    its episode's colour; the band around that episode's target (± the
    tolerance) and the end marker share that colour."""
    plt = _plt()
    from matplotlib.collections import LineCollection

    names = [k for k, v in episodes.items() if any("trajectory" in e for e in v)]
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.9 * len(names) + 0.6), sharex=True, squeeze=False)
    cmap = plt.get_cmap("coolwarm")
    norm = plt.Normalize(0, 1)
    for ax, name in zip(axes[:, 0], names):
        eps = [e for e in episodes[name] if "trajectory" in e][:n]
        for j, e in enumerate(eps):
            col = EPISODE_COLOURS[j % len(EPISODE_COLOURS)]
            tr = e["trajectory"]
            t, x, H = (np.asarray(tr[k]) for k in ("t", "x", "H"))
            ax.axhspan(e["target"] - tolerance, e["target"] + tolerance, color=col, alpha=0.28, lw=0)
            ax.plot(t, x, color=col, lw=5.5, alpha=0.9, solid_capstyle="round", zorder=2)  # the outline
            seg = np.stack([np.column_stack([t[:-1], x[:-1]]), np.column_stack([t[1:], x[1:]])], axis=1)
            lc = LineCollection(seg, cmap=cmap, norm=norm, linewidths=2.4, zorder=3)
            lc.set_array(np.clip(H[1:] / H_max, 0, 1))
            ax.add_collection(lc)
            ax.plot(t[-1], x[-1], "o" if e.get("success") else "X", mfc=col, mec="k", mew=0.8, ms=7, zorder=4)
        ax.autoscale_view()
        ax.set_ylabel("x [λ]")
        ax.set_title(f"{name}  (band: target ± tolerance, same colour as its episode's outline; "
                     "end: o success, X not)", fontsize=8, loc="left")
    axes[-1, 0].set_xlabel("t [T]")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=norm)
    fig.colorbar(sm, ax=axes[:, 0].tolist(), label=colour_label, fraction=0.03, pad=0.02)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def return_bars(results: dict, path):
    """``results``: fidelity -> comparison dict (``agents.evaluate.compare``)."""
    plt = _plt()
    fids = list(results)
    names = list(results[fids[0]]["controllers"])
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(names) + 2), 3.6))
    w = 0.8 / len(fids)
    for i, fid in enumerate(fids):
        c = results[fid]["controllers"]
        mu = [c[n]["return"]["mean"] if n in c else np.nan for n in names]
        ci = [c[n]["return"]["ci"] if n in c else np.nan for n in names]
        ax.bar(np.arange(len(names)) + (i - (len(fids) - 1) / 2) * w, mu, w, yerr=ci, capsize=2, label=fid)
    ax.set_xticks(np.arange(len(names)), names, rotation=30, ha="right")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("episode return (mean ± 95% CI)")
    ax.legend(fontsize=8, title="fidelity", title_fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def rollout_gif(env_id: str, ctrl, path, seed: int = 0, env_kwargs: dict | None = None, fps: float = 15.0,
                max_frames: int = 60):
    """One episode rendered with the env's rgb_array mode; returns the path,
    or None when the env cannot render."""
    import imageio.v2 as imageio

    from .evaluate import make_env

    env = make_env(env_id, "surrogate", env_kwargs, render_mode="rgb_array")
    obs, _ = env.reset(seed=int(seed))
    ctrl.reset(seed)
    frame = env.render()
    if frame is None:
        env.close()
        return None
    frames = [frame]
    for _ in range(max_frames - 1):
        obs, r, term, trunc, info = env.step(ctrl.act(env, obs))
        frames.append(env.render())
        if term or trunc:
            break
    env.close()
    imageio.mimsave(str(path), frames, duration=1.0 / fps, loop=0)
    return path


__all__ = ["learning_curve", "trajectories", "return_bars", "rollout_gif", "read_monitor"]
