"""Evaluation in action modes "stiffness" and "both" (issue 11, section 3).

The controllers: the trained agents (PPO, RecurrentPPO), the oracle of
``agents.flex_oracle`` (dynamic programming on the transient reduced model,
its hidden hair state known; the reference of the normalised score, = 1),
and the baselines of ``agents.baselines.flex_baselines`` (the quasi-static
bang-bang, which switches as if the hairs answered at once, and random).
They are designed on the transient model (``design_env``) and run on the
same held-out seeds (``agents.evaluate.EVAL_SEED0`` + i) through
``agents.evaluate.compare``; the metrics are those of the main job (return,
normalised score with a paired bootstrap CI, success with its Wilson
interval, time to target, energy per distance) plus the episodes ended by a
solver failure (``on_solver_error="truncate"``; counted, never dropped).

Transfer (``transfer``): the same controllers on ``fidelity="fsi"`` in the
loop.  There the oracle is the transient model's plan in closed loop, with
its φ tracked on the model (the FSI's hidden state is a hair shape); the
gap is the agent's fsi score minus its transient score on the same seeds.

Every function takes the data paths through ``env_kwargs``
(``stiffness_map``, ``transient_model``), so that the synthetic test tables
and the shipped ones go through the same code.
"""
from __future__ import annotations

import math

from .evaluate import compare, score_with_ci

FLEX_MODES = ("stiffness", "both")


def make_flex_env(env_id: str, env_kwargs: dict, fidelity: str = "transient", **extra):
    import gymnasium as gym

    import flagenv  # noqa: F401

    kw = dict(env_kwargs)
    kw.update(extra)
    kw["fidelity"] = fidelity
    if fidelity != "fsi":
        kw.pop("fsi_options", None)
    if kw.get("action_mode", "height") not in FLEX_MODES:
        raise ValueError(f"action_mode={kw.get('action_mode')!r}: the stiffness evaluation takes {FLEX_MODES}")
    return gym.make(env_id, **kw)


def flex_controllers(env_id: str, env_kwargs: dict, agents: dict | None = None, oracle: bool = True,
                     oracle_kwargs: dict | None = None) -> dict:
    """name -> controller: the agents (name -> controller), the oracle and
    the baselines, designed on the transient model."""
    from .baselines import flex_baselines

    design = make_flex_env(env_id, env_kwargs, "transient")
    ctrls = dict(agents or {})
    planner = None
    if oracle and type(design.unwrapped).__name__ == "ReachEnv":
        from .flex_oracle import FlexReachOracle

        ctrls["oracle"] = FlexReachOracle(design, **(oracle_kwargs or {}))
        # the same dynamic programming on the quasi-static model (no hidden state), acting on the
        # transient one: the best a controller can do that ignores the hairs' memory
        planner = FlexReachOracle(design, plan_env=make_flex_env(env_id, env_kwargs, "quasistatic"),
                                  **(oracle_kwargs or {}))
    ctrls.update(flex_baselines(design))
    if planner is not None:
        ctrls["qs-planner"] = planner
    return ctrls


def fsi_controllers(ctrls: dict) -> dict:
    """The controllers for fsi in the loop: the oracle becomes its tracking
    copy (the transient model's plans, φ tracked on the model); the others
    are unchanged."""
    out = {}
    for name, c in ctrls.items():
        out[name] = c.tracking_copy() if hasattr(c, "tracking_copy") else c
    return out


def evaluate_flex(env_id: str, ctrls: dict, env_kwargs: dict, episodes: int = 50, fidelity: str = "transient",
                  progress: bool = True, **kw) -> dict:
    """``agents.evaluate.compare`` in a stiffness mode (episodes ended by a
    solver failure are counted per controller: ``solver_failures``)."""
    env_kwargs = dict(env_kwargs)
    if fidelity != "fsi":
        env_kwargs.pop("fsi_options", None)
    r = compare(env_id, ctrls, fidelity, episodes, env_kwargs, progress=progress, **kw)
    r["mode"] = env_kwargs.get("action_mode")
    return r


def transfer(env_id: str, ctrls: dict, env_kwargs: dict, episodes: int = 5, fsi_options: dict | None = None,
             progress: bool = True) -> dict:
    """The controllers on fidelity "fsi" in the loop (``on_solver_error``
    "truncate", so a failure ends the episode and is counted)."""
    kw = dict(env_kwargs, on_solver_error="truncate")
    kw.pop("stiffness_map", None)
    kw.pop("transient_model", None)
    if fsi_options:
        kw["fsi_options"] = dict(fsi_options)
    return evaluate_flex(env_id, fsi_controllers(ctrls), kw, episodes, "fsi", progress=progress)


def is_flex_run(model_path) -> bool:
    """Whether the run at ``model_path`` was trained in a stiffness mode."""
    import json
    from pathlib import Path

    p = Path(model_path)
    cfg = (p if p.is_dir() else p.parent) / "config.json"
    if not cfg.exists():
        return False
    return json.loads(cfg.read_text()).get("env_kwargs", {}).get("action_mode", "height") in FLEX_MODES


def evaluate_flex_model(model_path, fidelities=("transient",), episodes: int = 50, out=None,
                        baselines: bool = True, oracle: bool = True, fsi_episodes: int = 5,
                        progress: bool = True, env_kwargs: dict | None = None, fsi_Fm=None,
                        fsi_hair_quantum=None) -> dict:
    """``agents.evaluate.evaluate_model`` for a run trained in a stiffness
    mode: the agent, the oracle and the baselines at ``transient`` (always:
    the reference of the transfer gap) and the other fidelities asked
    (``fsi``: ``fsi_episodes`` episodes); writes evaluation.json/.md.
    ``fsi_Fm`` and ``fsi_hair_quantum`` (height mode's) are not used: here Fm
    is the command and a fixed height is solved as it is."""
    import json
    from pathlib import Path

    from .evaluate import strip_raw
    from .train import TrainedAgent

    agent = TrainedAgent(model_path)
    kw = dict(agent.env_kwargs)
    kw.update(env_kwargs or {})
    env_id = agent.env_id
    if baselines or oracle:
        ctrls = flex_controllers(env_id, kw, {agent.name: agent}, oracle=oracle)
        if not baselines:
            ctrls = {k: v for k, v in ctrls.items() if k in (agent.name, "oracle")}
    else:
        ctrls = {agent.name: agent}
    fids = [f for f in fidelities if f not in ("surrogate",)] or ["transient"]
    if "transient" not in fids:
        fids.insert(0, "transient")
    results = {}
    for fid in fids:
        if fid == "fsi":
            results[fid] = transfer(env_id, ctrls, kw, fsi_episodes, fsi_options=kw.get("fsi_options"),
                                    progress=progress)
        else:
            results[fid] = evaluate_flex(env_id, ctrls, kw, episodes, fid, progress=progress)
    report = "\n\n".join(flex_table(r) for r in results.values())
    if "fsi" in results and "oracle" in ctrls and "random" in ctrls:
        report += "\n\nTransfer (trained on the transient model):\n\n" + transfer_table(
            transfer_rows(results["transient"], results["fsi"], [agent.name]))
    p = Path(model_path)
    out = Path(out) if out is not None else (p if p.is_dir() else p.parent)
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(json.dumps({f: strip_raw(r, True) for f, r in results.items()}, indent=1,
                                                    default=float))
    (out / "evaluation.md").write_text(report + "\n")
    return {"results": results, "markdown": report}


# -- reporting -----------------------------------------------------------------
def _fmt(m, digits=3, pct=False):
    if m is None or m.get("n", 1) == 0 or m["mean"] != m["mean"]:
        return "–"
    mu, ci = m["mean"], m["ci"]
    if pct:
        return f"{100 * mu:.0f}% [{100 * m['lo']:.0f}, {100 * m['hi']:.0f}]" if "lo" in m else f"{100 * mu:.0f}%"
    return f"{mu:.{digits}f} ± {ci:.{digits}f}" if ci == ci else f"{mu:.{digits}f}"


def flex_table(result: dict) -> str:
    """The controllers' table of one evaluation (mean ± 95% CI)."""
    kw = result.get("env_kwargs", {})
    lines = [f"**{result['env_id']}**, action_mode `{kw.get('action_mode')}`, fidelity `{result['fidelity']}`, "
             f"{result['episodes']} episodes, seeds {result['seeds'][0]}–{result['seeds'][1]} (the same for every "
             "controller); mean ± 95% CI.", "",
             "| controller | return | normalised score | success | time to target [T] | energy / distance "
             "[P_ref·T/λ] | solver failures | above the oracle |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in result["controllers"].items():
        vs = s.get("vs_oracle")
        above = "–" if not vs or vs["n"] == 0 else f"{vs['n_beats']}/{vs['n']}" + (
            f" (max +{vs['max_excess']:.4f})" if vs["max_excess"] > 1e-9 else "")
        lines.append(f"| {name} | {_fmt(s['return'])} | {_fmt(s.get('score'))} | {_fmt(s['success'], pct=True)} "
                     f"| {_fmt(s['time_to_target'], 1)} | {_fmt(s['energy_per_distance'], 1)} "
                     f"| {s.get('solver_failures', 0)}/{s['success']['n']} | {above} |")
    return "\n".join(lines)


def gap_to_oracle(result: dict, name: str = "qs-bang-bang") -> dict:
    """1 − the normalised score of ``name`` (the oracle is 1), with its CI.
    For ``name="qs-planner"`` (the oracle's dynamic programming on the
    quasi-static model) this is what the hairs' memory is worth; for the
    quasi-static bang-bang it also holds what a relay rule loses to planning."""
    s = result["controllers"][name]["score"]
    return {"gap": 1.0 - s["mean"], "lo": 1.0 - s["hi"], "hi": 1.0 - s["lo"]}


def transfer_rows(ref: dict, fsi: dict, agents) -> list:
    """Per agent: (name, fsi episodes, fsi score, transient score on the same
    seeds, gap, fsi success, solver failures)."""
    rows = []
    n = fsi["episodes"]
    raw_r = ref["episodes_raw"]
    raw_f = fsi.get("episodes_raw", {})
    for name in agents:
        s = fsi["controllers"].get(name)
        if s is None:
            continue
        sc = s.get("score", {}).get("mean", float("nan"))
        normalised_by = "fsi oracle and random"
        if not math.isfinite(sc) and name in raw_f and {"random", "oracle"} <= set(raw_r):
            # oracle and random not run on fsi (each fsi step costs seconds): the fsi returns are
            # normalised by the transient model's oracle and random on the same seeds
            sc = score_with_ci(raw_f[name][:n], raw_r["random"][:n], raw_r["oracle"][:n])["mean"]
            normalised_by = "transient oracle and random, same seeds"
        base = score_with_ci(raw_r[name][:n], raw_r["random"][:n], raw_r["oracle"][:n])["mean"] \
            if {name, "random", "oracle"} <= set(raw_r) else float("nan")
        rows.append({"controller": name, "episodes": n, "score_fsi": sc, "score_transient": base,
                     "normalised_by": normalised_by,
                     "gap": sc - base if math.isfinite(sc) and math.isfinite(base) else float("nan"),
                     "return_fsi": s["return"]["mean"], "success_fsi": s["success"]["mean"],
                     "solver_failures": s.get("solver_failures", 0)})
    return rows


def transfer_table(rows: list) -> str:
    lines = ["| controller | fsi episodes | fsi return | fsi score | transient score, same seeds | gap | fsi success "
             "| solver failures | fsi score normalised by |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['episodes']} | {r['return_fsi']:.3f} | {r['score_fsi']:.3f} | "
                     f"{r['score_transient']:.3f} | {r['gap']:+.3f} | {100 * r['success_fsi']:.0f}% | "
                     f"{r['solver_failures']} | {r.get('normalised_by', 'fsi oracle and random')} |")
    return "\n".join(lines)


__all__ = ["make_flex_env", "flex_controllers", "evaluate_flex_model", "is_flex_run", "fsi_controllers", "evaluate_flex", "transfer", "flex_table",
           "gap_to_oracle", "transfer_rows", "transfer_table"]
