"""The speed/accuracy trade of the fidelity ladder, measured.

``flagenv bench`` (and ``scripts/bench_fidelity.py``) runs every rung at two
or three resolutions over a fixed suite of scenes, compares each cycle-
averaged U with a reference (the finest rigid BEM, or the finest FSI for
flexible hairs), and writes JSON, a Markdown table and a log-log Pareto plot
(error against cost).

Work is spread over a local process pool with a progress bar, or over a Dask
cluster when given a scheduler address (``--dask tcp://host:8786``); the
cases are plain picklable dicts, so nothing else changes.
"""
from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import dataclass

import numpy as np

from ..physics.fsi import STEPS_PER_CYCLE

# --------------------------------------------------------------------------
# the suite
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """A benchmark scene.  ``W`` set puts the swimmer in a channel (walls at
    y = ±W/2, offset ``y0``, angle ``theta``; ``domain="channel"``); ``mode``
    None is the package default (paper mode), and the channel scenes run free
    mode, where the walls' V and Ω exist."""
    name: str
    A: float = 0.05
    L: float = 1.0
    H: float = 0.0
    Nm: int = 16
    Fm: float = 0.0
    W: float | None = None
    y0: float = 0.0
    theta: float = 0.0
    mode: str | None = None

    @property
    def channel(self) -> bool:
        return self.W is not None

    def physical(self) -> dict:
        d = {"A": self.A, "L": self.L, "H": self.H, "Nm": self.Nm if self.H > 0 else 0, "Fm": self.Fm}
        if self.mode is not None:
            d["mode"] = self.mode
        if self.channel:
            d.update(W=self.W, y0=self.y0, theta=self.theta)
        return d


SCENES = (
    Scene("smooth"),
    Scene("smooth, A*=0.1", A=0.1),
    Scene("smooth, L*=3", L=3.0),
    Scene("H*=1/16", H=1 / 16),
    Scene("H*=1/8", H=1 / 8),
    Scene("H*=3/16", H=3 / 16),
    Scene("H*=1/8, Nm=4", H=1 / 8, Nm=4),
    Scene("H*=1/8, L*=3", H=1 / 8, L=3.0),
    Scene("H*=1/8, A*=0.1", H=1 / 8, A=0.1),
    Scene("Fm=0.1", H=1 / 8, Nm=8, A=0.1, Fm=0.1),
    Scene("Fm=2", H=1 / 8, Nm=8, A=0.1, Fm=2.0),
    Scene("Fm=10", H=1 / 8, Nm=8, A=0.1, Fm=10.0),
    # channel scenes: the environments' swimmer between walls at y = ±1 (W = 2 λ), free mode
    Scene("channel W=2, centre, smooth", W=2.0, mode="free"),
    Scene("channel W=2, centre, H*=1/8", H=1 / 8, W=2.0, mode="free"),
    Scene("channel W=2, y0=0.6, smooth", W=2.0, y0=0.6, mode="free"),
    Scene("channel W=2, y0=0.6, H*=1/8", H=1 / 8, W=2.0, y0=0.6, mode="free"),
    Scene("channel W=2, y0=0.5, θ=0.2, H*=1/8", H=1 / 8, W=2.0, y0=0.5, theta=0.2, mode="free"),
)

# rung -> list of (label, resolution options).  Rigid rungs take
# n_per_wavelength and a hair-resolution multiplier; fsi also steps per cycle.
RUNGS = {
    "bem": [("coarse", {"n": 32, "hair_x": 1}), ("default", {"n": 64, "hair_x": 1}), ("fine", {"n": 128, "hair_x": 2})],
    "rft": [("coarse", {"n": 32, "hair_x": 1}), ("default", {"n": 64, "hair_x": 1}), ("fine", {"n": 128, "hair_x": 2})],
    "envelope": [("-", {})],
    "surrogate": [("-", {})],
    "fsi": [("coarse", {"n": 32, "hair_x": 1, "steps": 32}), ("default", {"n": 64, "hair_x": 1, "steps": 64})],
}
REFERENCE = {"rigid": ("bem", {"n": 256, "hair_x": 4}), "flexible": ("fsi", {"n": 64, "hair_x": 1, "steps": 128})}
QUICK_SCENES = ("smooth", "H*=1/8", "H*=1/8, Nm=4", "Fm=2", "channel W=2, y0=0.6, H*=1/8")
# A channel scene's rungs: bem with the walls (ChannelBEM) at RUNGS["bem"]'s
# resolutions, and these wall-less rungs on the same swimmer in free space
# (label FREE_LABEL), whose error against the channel reference is the cost of
# ignoring the walls.  rft, envelope and surrogate have no walls.
CHANNEL_FREE_RUNGS = {"bem": {"n": 64, "hair_x": 1}, "rft": {"n": 64, "hair_x": 1}}
FREE_LABEL = "free space"


def _params(scene: dict, res: dict, walls: bool = True):
    """The case's ``SwimmerParams``; ``walls=False`` is a channel scene's
    swimmer in free space (same shape, mode and resolution, no walls)."""
    from ..physics.params import SwimmerParams, default_n_per_hair

    H, Nm = scene["H"], scene["Nm"]
    n = int(res.get("n", 64))
    if scene["L"] > 2 and n > 128:  # keep the long-body reference affordable (documented in docs/fidelity.md)
        n = 128
    n_hair = default_n_per_hair(H, Nm) * int(res.get("hair_x", 1))
    kw = {"mode": scene["mode"]} if scene.get("mode") else {}
    if scene.get("W") is not None and walls:
        kw.update(domain="channel", W=scene["W"], y0=scene["y0"], theta=scene["theta"])
    return SwimmerParams(A=scene["A"], L=scene["L"], H=H, Nm=Nm, n_per_wavelength=n, n_per_hair=n_hair, phases=16,
                         **kw)


def make_cases(scenes=SCENES, rungs=RUNGS):
    """Every (scene, rung, resolution) that the rung can answer, plus the
    references.  A case is a plain dict (picklable for pools and Dask)."""
    cases = []
    for sc in scenes:
        flexible = sc.Fm > 0
        ref_rung, ref_res = REFERENCE["flexible" if flexible else "rigid"]
        cases.append({"scene": sc.name, **sc.physical(), "rung": ref_rung, "label": "reference", "res": ref_res})
        if sc.channel:
            if flexible:
                raise ValueError(f"scene {sc.name!r}: the bench's channel scenes are rigid (FSI rows not built)")
            for label, res in rungs.get("bem", ()):
                cases.append({"scene": sc.name, **sc.physical(), "rung": "bem", "label": label, "res": res})
            for rung, res in CHANNEL_FREE_RUNGS.items():
                if rung in rungs:
                    cases.append({"scene": sc.name, **sc.physical(), "rung": rung, "label": FREE_LABEL, "res": res,
                                  "walls": False})
            continue
        for rung, levels in rungs.items():
            if rung == "fsi" and not flexible:
                continue  # rigid scenes: the FSI rung is the BEM with extra work
            if rung == "surrogate" and (flexible or (sc.A, sc.L, sc.Nm) != (0.05, 1.0, 16)):
                continue  # outside the shipped table: it refuses rather than extrapolates
            for label, res in levels:
                cases.append({"scene": sc.name, **sc.physical(), "rung": rung, "label": label, "res": res})
    return cases


def run_case(case: dict) -> dict:
    """Solve one case; time it (median over repeats for the cheap rungs)."""
    from .solve import make_solver

    rung, res = case["rung"], case["res"]
    walls = case.get("W") is not None and case.get("walls", True)
    # The rigid rungs (bem, rft, envelope) answer a flexible scene with rigid
    # hairs: that is what choosing them costs, and the error column shows it.
    opts = {"Fm": case["Fm"], "steps_per_cycle": int(res.get("steps", STEPS_PER_CYCLE))} if rung == "fsi" else {}
    out = {k: case[k] for k in ("scene", "A", "L", "H", "Nm", "Fm", "rung", "label")}
    if case.get("W") is not None:
        out.update(mode=case.get("mode"), W=case["W"], y0=case["y0"], theta=case["theta"], walls=walls)
    try:
        p = _params(case, res, walls=walls)
    except Exception as exc:
        out.update(U=None, power=None, wall_per_cycle_s=None, repeats=0, error=f"{type(exc).__name__}: {exc}")
        return out
    out["resolution"] = {"n_per_wavelength": p.n_per_wavelength, "n_per_hair": p.n_per_hair, **{
        k: v for k, v in res.items() if k == "steps"}}
    try:
        times = []
        budget = 0.3  # [s] repeat cheap rungs until this much time is spent, for a median
        while True:
            t0 = time.perf_counter()
            r = make_solver(p, rung, **opts).cycle()
            times.append(time.perf_counter() - t0)
            if rung in ("bem", "fsi") or sum(times) > budget or len(times) >= 2000:
                break
        if case.get("W") is not None:  # the walls' V and Ω (zero in free space by symmetry)
            out.update(V=float(r.V), Omega=float(r.Omega))
        out.update(U=float(r.U), power=float(r.power), wall_per_cycle_s=statistics.median(times), repeats=len(times),
                   error=None)
        if rung == "fsi":
            out["cycles"] = int(getattr(r, "cycles", 1))
            out["wall_per_cycle_s"] = out["wall_per_cycle_s"] / max(1, out["cycles"])
    except Exception as exc:  # recorded, never hidden: the table shows the failure
        out.update(U=None, power=None, wall_per_cycle_s=None, repeats=0, error=f"{type(exc).__name__}: {exc}")
    return out


def execute(cases, *, workers: int | None = None, dask_address: str | None = None, progress: bool = True):
    """Run cases on a local process pool (default) or a Dask cluster."""
    from tqdm import tqdm

    if dask_address is not None:
        from dask.distributed import Client, as_completed

        client = Client(dask_address) if isinstance(dask_address, str) else dask_address
        futs = client.map(run_case, cases, pure=False)
        results = [f.result() for f in tqdm(as_completed(futs), total=len(futs), disable=not progress, desc="bench")]
        if isinstance(dask_address, str):
            client.close()
        return results
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        return [run_case(c) for c in tqdm(cases, disable=not progress, desc="bench")]
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = [ex.submit(run_case, c) for c in cases]
        return [f.result() for f in tqdm(as_completed(futs), total=len(futs), disable=not progress, desc="bench")]


def summarise(results):
    """Attach the reference, errors and speed-ups to every row."""
    refs = {r["scene"]: r for r in results if r["label"] == "reference"}
    rows = []
    for r in results:
        ref = refs.get(r["scene"])
        row = dict(r)
        if ref is None or ref["U"] is None or r["U"] is None:
            row.update(U_ref=None if ref is None else ref["U"], abs_err=None, rel_err=None, sign_error=None,
                       speedup=None)
        else:
            row["U_ref"] = ref["U"]
            row["abs_err"] = abs(r["U"] - ref["U"])
            row["rel_err"] = row["abs_err"] / abs(ref["U"])
            row["sign_error"] = bool(np.sign(r["U"]) != np.sign(ref["U"]))
            row["speedup"] = ref["wall_per_cycle_s"] / r["wall_per_cycle_s"] if r["wall_per_cycle_s"] else None
        rows.append(row)
    order = {s.name: i for i, s in enumerate(SCENES)}
    rung_order = {k: i for i, k in enumerate(("reference", "fsi", "bem", "rft", "envelope", "surrogate"))}
    rows.sort(key=lambda x: (order.get(x["scene"], 99), rung_order.get("reference" if x["label"] == "reference"
                                                                        else x["rung"], 9), x["label"]))
    return rows


def markdown(rows) -> str:
    lines = ["| scene | rung | resolution | U [λ/T] | U_ref | abs err | rel err | sign | time/cycle [s] | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rung = "**reference** " + r["rung"] if r["label"] == "reference" else r["rung"]
        res = r["label"]
        if r["U"] is None:
            lines.append(f"| {r['scene']} | {rung} | {res} | failed: {r['error'][:60]} | | | | | | |")
            continue
        fmt = lambda v, f: "" if v is None else format(v, f)  # noqa: E731
        sign = "" if r.get("sign_error") is None else ("**WRONG**" if r["sign_error"] else "ok")
        lines.append(f"| {r['scene']} | {rung} | {res} | {r['U']:.5f} | {fmt(r.get('U_ref'), '.5f')} | "
                     f"{fmt(r.get('abs_err'), '.1e')} | {fmt(r.get('rel_err'), '.1%')} | {sign} | "
                     f"{r['wall_per_cycle_s']:.2e} | {fmt(r.get('speedup'), '.3g')} |")
    chan = [r for r in rows if r.get("W") is not None]
    if chan:
        lines += ["", "Channel scenes (free mode; walls at y = ±W/2).  `free space` rows answer the same swimmer "
                  "without walls: their error is the cost of ignoring the walls.", "",
                  "| scene | rung | resolution | walls | U [λ/T] | V [λ/T] | Ω [rad/T] | rel err U | time/cycle [s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in chan:
            rung = "**reference** " + r["rung"] if r["label"] == "reference" else r["rung"]
            if r["U"] is None:
                lines.append(f"| {r['scene']} | {rung} | {r['label']} | | failed: {r['error'][:60]} | | | | |")
                continue
            err = "" if r.get("rel_err") is None else format(r["rel_err"], ".1%")
            lines.append(f"| {r['scene']} | {rung} | {r['label']} | {'yes' if r.get('walls', True) else '**no**'} | "
                         f"{r['U']:.5f} | {r.get('V', 0.0):.2e} | {r.get('Omega', 0.0):.2e} | {err} | "
                         f"{r['wall_per_cycle_s']:.2e} |")
    return "\n".join(lines)


def pareto_plot(rows, path) -> None:
    """Log-log error against cost, one colour per rung.  Wrong-sign points are
    circled and labelled with their scene, once per (scene, rung) group.
    Channel scenes are squares (with the walls) and crosses (the same swimmer
    in free space, the error of ignoring the walls)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.6))
    colors = {"fsi": "C3", "bem": "C0", "rft": "C1", "envelope": "C2", "surrogate": "C4"}
    wrong = {}  # (scene, rung) -> [(x, y), ...]
    for rung, c in colors.items():
        sel = [r for r in rows if r["rung"] == rung and r["label"] != "reference" and r.get("rel_err") is not None]
        if not sel:
            continue
        x = [r["wall_per_cycle_s"] for r in sel]
        y = [max(r["rel_err"], 1e-6) for r in sel]
        kind = ["free" if r.get("W") is None else ("walls" if r.get("walls", True) else "nowalls") for r in sel]
        for k, marker, lab in (("free", "o", rung), ("walls", "s", f"{rung}, channel"),
                               ("nowalls", "x", f"{rung}, channel scene in free space")):
            pts = [(xx, yy) for xx, yy, kk in zip(x, y, kind) if kk == k]
            if pts:
                ax.scatter(*zip(*pts), c=c, label=lab, s=22 if marker != "x" else 30, alpha=0.8, marker=marker)
        for xx, yy, r in zip(x, y, sel):
            if r["sign_error"]:
                wrong.setdefault((r["scene"], rung), []).append((xx, yy))
    for i, ((scene, rung), pts) in enumerate(wrong.items()):
        xs, ys = zip(*pts)
        ax.scatter(xs, ys, facecolors="none", edgecolors="k", s=70, lw=0.8,
                   label="wrong sign" if i == 0 else None)
        # the label sits right of the group's rightmost point, at the group's mean height
        ax.annotate(scene, (max(xs), math.exp(statistics.fmean(map(math.log, ys)))), xytext=(7, 0),
                    textcoords="offset points", va="center", fontsize=8, color=colors[rung],
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per cycle [s]")
    ax.set_ylabel("relative error in U (vs reference)")
    ax.set_title("fidelity ladder: error vs cost (circled and labelled: wrong sign)", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_bench(*, quick: bool = False, workers=None, dask_address=None, progress=True):
    scenes = tuple(s for s in SCENES if s.name in QUICK_SCENES) if quick else SCENES
    t0 = time.perf_counter()
    rows = summarise(execute(make_cases(scenes), workers=workers, dask_address=dask_address, progress=progress))
    return rows, time.perf_counter() - t0
