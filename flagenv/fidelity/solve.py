"""One interface over every fidelity: ``make_solver(params, fidelity)`` returns
an object with ``cycle() -> CycleResult``; ``swimming_velocity`` adds U*.

Fidelity rungs (cheapest last):

* ``fsi``       flexible hairs, beams coupled implicitly to the Stokeslet fluid
* ``bem``       rigid hairs, full hydrodynamic interactions
* ``rft``       resistive-force theory, no interactions
* ``envelope``  envelope theory, paper Eqs. (7)-(9)
* ``surrogate`` the cycle map tabulated from bem (or fsi), interpolated
"""
from __future__ import annotations

import importlib
import time

from ..physics.geometry import build_topology
from ..physics.params import SwimmerParams
from .auto import choose_auto

FIDELITIES = ("fsi", "bem", "rft", "envelope", "surrogate")

# fidelity -> (module, class); imported lazily so that a rung's own
# dependencies are paid for only when it is used.
_REGISTRY = {
    "bem": ("flagenv.physics.bem", "RigidBEM"),
    "fsi": ("flagenv.physics.fsi", "FlexibleFSI"),
    "rft": ("flagenv.fidelity.rft", "RFTSolver"),
    "envelope": ("flagenv.fidelity.envelope", "EnvelopeModel"),
    "surrogate": ("flagenv.fidelity.surrogate_solver", "SurrogateSolver"),
}


def resolve_fidelity(fidelity: str | None, Fm: float | None) -> str:
    """``None`` means fsi when a non-zero Fm is given, else bem.  Fm = 0
    means rigid hairs."""
    if fidelity is None:
        return "fsi" if (Fm is not None and Fm > 0) else "bem"
    if fidelity not in FIDELITIES + ("auto",):
        raise ValueError(f"fidelity={fidelity!r} is not one of {FIDELITIES + ('auto',)}")
    return fidelity


WALL_FIDELITIES = ("bem", "fsi")  # the rungs that model channel walls (domain="channel")
ROW_FIDELITIES = ("bem", "rft", "fsi")  # the rungs that take unequal hair rows (H_top != H_bottom)
_ROW_REFUSAL = {
    "envelope": "envelope theory (paper Eq. (9), one height H both sides)",
    "surrogate": "the surrogate (its tables are over symmetric H)",
    "auto": "fidelity 'auto' (benchmarked on symmetric swimmers)",
}


def check_rows(params: SwimmerParams, fidelity: str) -> None:
    """One-line ValueError if ``fidelity`` cannot take the swimmer's hair rows
    (only ``ROW_FIDELITIES`` take unequal rows); the rungs refuse them
    themselves too, this lets callers refuse before any work."""
    if fidelity not in ROW_FIDELITIES:
        params.require_symmetric_rows(_ROW_REFUSAL.get(fidelity, f"fidelity {fidelity!r}"))


def make_solver(params: SwimmerParams, fidelity: str = "bem", **options):
    fidelity = resolve_fidelity(fidelity, options.get("Fm"))
    if params.domain == "channel" and fidelity not in WALL_FIDELITIES:
        raise ValueError(f"fidelity={fidelity!r} has no channel walls; domain='channel' runs with {WALL_FIDELITIES}")
    module, cls = _REGISTRY[fidelity]
    if fidelity == "bem" and params.domain == "channel":
        module, cls = "flagenv.physics.channel", "ChannelBEM"
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:  # a rung not built in this version
        raise ValueError(f"fidelity={fidelity!r} is not available in this installation ({exc})") from exc
    check_rows(params, fidelity)  # FlexibleFSI bends one hair height both sides
    if options.get("Fm_bottom") is not None and fidelity != "fsi":
        raise ValueError(f"Fm_bottom={options['Fm_bottom']}: rows of different rigidity need fidelity 'fsi', not {fidelity!r}")
    if fidelity == "bem":
        Fm = options.pop("Fm", None)
        if Fm:  # a rigid-hair solver asked for flexible hairs
            raise ValueError(f"Fm={Fm}: fidelity 'bem' has rigid hairs (Fm = 0); use fidelity 'fsi'")
    return getattr(mod, cls)(params, **options)


def resolution_used(res, fidelity: str) -> dict:
    """The resolution a cycle ran at, which can differ from the requested
    ``n_per_wavelength``, ``n_per_hair`` and ``phases``:

    * ``n_per_wavelength_used``: flagellum elements per wavelength.  The mesh
      is cut at every hair root (``geometry.build_topology``), so a mesh
      coarser than the hair spacing λ/Nm is refined.
    * ``n_per_hair_used``: elements per hair side (None without hairs).
    * ``phases_used``: samples of the cycle average (the FSI's time steps).

    The surrogate reports its table's resolution (its result carries the
    table's parameters); the envelope is a closed form, with neither mesh nor
    phases (all None).
    """
    if fidelity == "envelope":
        return {"n_per_wavelength_used": None, "n_per_hair_used": None, "phases_used": None}
    p = res.params
    topo = build_topology(p)
    return {"n_per_wavelength_used": (topo.X.size - (0 if topo.period else 1)) / p.L,
            "n_per_hair_used": p.n_per_hair if p.has_hairs else None,
            "phases_used": len(res.U_t)}


def swimming_velocity(params: SwimmerParams, fidelity: str | None = None, *, progress: bool = False, **options) -> dict:
    """Cycle-averaged swimming of ``params`` and U* = U / U_smooth, where
    U_smooth is the smooth flagellum at the same A*, L*, mode, domain and
    resolution (always with the same fidelity's rigid model, so that U*
    compares like with like).

    Returns a flat dict: U, V, Omega [λ/T, rad/T] in the body frame
    (``frame`` = "body"; in a channel ``U_lab``, ``V_lab`` along and across
    the channel, and ``far_field``), U_smooth, U_star, power
    [μλ²/T²], wall_time_s, fidelity, counters, every parameter as requested,
    and the resolution actually used (``resolution_used``).
    """
    fidelity = resolve_fidelity(fidelity, options.get("Fm"))
    t0 = time.perf_counter()
    choice = None
    if fidelity == "auto":
        check_rows(params, "auto")
        fidelity, params, options, choice = choose_auto(params, options)
    res = make_solver(params, fidelity, **options).cycle(progress=progress)
    if params.has_hairs:
        # A smooth flagellum has no hairs to bend: its FSI answer is the rigid one.
        smooth_fid, smooth_opts = ("bem", {}) if fidelity == "fsi" else (fidelity, options)
        U_smooth = make_solver(params.smooth(), smooth_fid, **smooth_opts).cycle().U
    else:
        U_smooth = res.U
    if U_smooth == 0:
        raise ValueError("the smooth flagellum does not swim at these parameters; U* is undefined")
    wall = time.perf_counter() - t0
    out = {
        "U": res.U,
        "V": res.V,
        "Omega": res.Omega,
        "U_smooth": U_smooth,
        "U_star": res.U / U_smooth,
        "power": res.power,
        "wall_time_s": wall,
        "fidelity": fidelity,
        **params.as_dict(),
        **{k: v for k, v in res.counters.items()},
        **resolution_used(res, fidelity),
    }
    if choice is not None:
        out["auto_choice"] = {"fidelity": choice.fidelity, "resolution": choice.resolution, "scene": choice.scene,
                              "rel_err": choice.rel_err, "reason": choice.reason}
    out["frame"] = getattr(res, "frame", "body")  # U, V: along and across the body's axis
    for extra in ("Fm", "Fm_bottom", "cycles", "converged", "newton_iterations_max", "steps_per_cycle",
                  "U_lab", "V_lab", "far_field", "Q", "dp", "method", "cell_length", "n_wall_nodes"):
        if hasattr(res, extra):
            out[extra] = getattr(res, extra)
    return out
