"""The transient reduced model of the flexible hairs: the steady table over
(H, Fm) (``stiffness_map.StiffnessMap``) plus one hidden hair state per
swimmer that relaxes toward its steady value at measured rates, different
for softening and stiffening.

Units: H [λ], times [T] (beats), U [λ/T], power [μλ²/T²]; Fm and ln Fm are
dimensionless.

The hidden state
----------------
φ = ln Fm_eff: the flexibility number whose *steady* gait the hairs'
current shape looks like.  The swimmer's velocity and power are read from
the steady table at (H, Fm_eff), not at the material's own Fm.  When the
material's rigidity changes (its Fm, ``φ* = ln Fm``, set by the env's
material lag), the hairs do not follow at once: made floppy they bend over
several to tens of beats, made stiff they straighten at their own rate.  The
model is a first-order relaxation

    dφ/dt = −(φ − φ*) / τ_d(φ*)        [τ in beats T]

with d = "softening" when φ* > φ (Fm rising toward the target) and
"stiffening" when φ* < φ.  τ depends on the direction and on the target
ln Fm* (the rate at which a gait settles is that of the state it settles
into: the beat map's leading eigenvalue there); it is tabulated from the
step-response rows and interpolated linearly in ln Fm*, held at the end
values outside the calibrated range (``RelaxationRates.calibrated_range``
says where).  Over a time step Δt the update is exact for a fixed target:

    φ(t + Δt) = φ* + (φ(t) − φ*) exp(−Δt / τ)

and the step's U and P are read at the midpoint value
φ* + (φ(t) − φ*) exp(−Δt / 2τ).  A height change carries φ over unchanged
(``rescale_height`` stretches each hair's shape along its length, so the
shape keeps looking like the same Fm) while the target moves with the
fixed-material rule Fm = Fm_ref (H/H_ref)³.

The **quasi-static** model is the same table with φ = φ* at every instant
(``rates=None``): the hairs answer at once.  The two are selectable so that
their errors against the FSI can be compared.

Calibration
-----------
The step-response table (``data/step_response.json``, format
``flagenv-step-response/1``) holds one row per switch a → b of Fm (kind
"Fm", H fixed) or of H at fixed material (kind "H"): the steady U at a and
b, the cycle-mean U of each beat after the switch (``U_beat``), and the
fitted per-beat contraction ρ of U_beat − U_b (``rate``, ``tau_beats =
−1/ln ρ``).  ``fit_rates(rows)`` takes τ = tau_beats per row (else −1/ln rate, else
beats_to_90/ln 10 for a response too short for a rate fit); with a table
(``fit_rates(rows, table=...)``, what the environments do) it instead fits
τ per row so that this model's per-beat U (the same discrete updates as
the envs, ``SUBSTEPS_PER_BEAT`` substeps per beat, each read over its own
phase window) matches ``U_beat`` in least squares, which also accounts for
U being nonlinear in ln Fm (a fit with one update per beat gave τ that, in
the envs' four substeps, lagged the FSI: 7.2 % RMS U error against 4.2 %
on the first two held-out model-error sequences); a row outside the table falls back to its own
fits.  Rows with the same (direction, Fm_b) are averaged in ln τ.

Importable without gymnasium.
"""
from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .surrogate import DATA_DIR, phase_weights

STEP_RESPONSE = DATA_DIR / "step_response.json"
STEP_RESPONSE_FORMAT = "flagenv-step-response/1"
DIRECTIONS = ("softening", "stiffening")
MODELS = ("transient", "quasistatic")
STEP_RESPONSE_COMMAND = "python scripts/step_response.py"
_ROW_KEYS = ("kind", "H_a", "H_b", "Fm_a", "Fm_b", "direction", "U_a", "U_b", "U_beat")


def load_step_response(path=None) -> dict:
    """The step-response table at ``path`` (default: the shipped one),
    checked for its format and row keys."""
    path = Path(path) if path is not None else STEP_RESPONSE
    if not path.exists():
        from .stiffness_map import MissingDataError

        raise MissingDataError(f"step-response table {path} not found: build it with {STEP_RESPONSE_COMMAND} "
                               "(or pass step_response=PATH, or fidelity='quasistatic')")
    with open(path) as fh:
        d = json.load(fh)
    if d.get("format") != STEP_RESPONSE_FORMAT:
        raise ValueError(f"{path}: not a {STEP_RESPONSE_FORMAT} file (format={d.get('format')!r})")
    rows = d.get("rows")
    if not isinstance(rows, list) or not rows:
        raise ValueError(f"{path}: no rows")
    for i, r in enumerate(rows):
        missing = [k for k in _ROW_KEYS if k not in r]
        if missing:
            raise ValueError(f"{path}: row {i} lacks {missing}")
        if r["direction"] not in DIRECTIONS:
            raise ValueError(f"{path}: row {i} direction={r['direction']!r} is not one of {DIRECTIONS}")
        if r["kind"] not in ("Fm", "H"):
            raise ValueError(f"{path}: row {i} kind={r['kind']!r} is not 'Fm' or 'H'")
    d["path"] = str(path)
    return d


@dataclass
class RelaxationRates:
    """τ [beats] per direction as a function of the target ln Fm*:
    ``lnFm[d]`` ascending, ``tau[d]`` at those points (piecewise linear in
    between, the end values outside).  ``rows`` records what each row gave."""

    lnFm: dict
    tau: dict
    source: str = ""
    method: str = ""
    rows: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def __post_init__(self):
        for d in DIRECTIONS:
            if d not in self.lnFm or len(self.lnFm[d]) == 0:
                raise ValueError(f"no usable step-response rows for direction {d!r}: the transient model needs "
                                 "both softening and stiffening rates")
            self.lnFm[d] = np.asarray(self.lnFm[d], float)
            self.tau[d] = np.asarray(self.tau[d], float)
            if not (np.all(np.isfinite(self.tau[d])) and np.all(self.tau[d] > 0)):
                raise ValueError(f"relaxation times for {d!r} must be finite and > 0, got {self.tau[d]}")
        # fast paths: tables for the scalar and the batched lookup
        self._soft = (self.lnFm["softening"], self.tau["softening"])
        self._stiff = (self.lnFm["stiffening"], self.tau["stiffening"])
        self._lists = {d: (self.lnFm[d].tolist(), self.tau[d].tolist()) for d in DIRECTIONS}

    def tau_scalar(self, softening: bool, lnFm_target: float) -> float:
        """``tau_at`` for one float (pure Python, the single env's hot path)."""
        x, y = self._lists["softening" if softening else "stiffening"]
        if lnFm_target <= x[0]:
            return y[0]
        if lnFm_target >= x[-1]:
            return y[-1]
        k = bisect.bisect_right(x, lnFm_target) - 1
        return y[k] + (y[k + 1] - y[k]) * (lnFm_target - x[k]) / (x[k + 1] - x[k])

    def calibrated_range(self) -> dict:
        """direction -> (Fm*_min, Fm*_max) covered by the rows."""
        return {d: (float(np.exp(self.lnFm[d][0])), float(np.exp(self.lnFm[d][-1]))) for d in DIRECTIONS}

    def tau_at(self, direction: str, lnFm_target):
        """τ [beats] for ``direction`` at the target ln Fm* (scalar or array)."""
        x, y = self._soft if direction == "softening" else self._stiff
        return np.interp(lnFm_target, x, y)

    def as_dict(self) -> dict:
        return {"source": self.source, "method": self.method,
                "Fm_target": {d: np.exp(self.lnFm[d]).tolist() for d in DIRECTIONS},
                "tau_beats": {d: self.tau[d].tolist() for d in DIRECTIONS}, "skipped": self.skipped}


def _row_tau(r: dict) -> tuple[float | None, str]:
    """τ [beats] from a row's own fits: tau_beats, else −1/ln rate, else
    beats_to_90 / ln 10 (an exponential reaches 90 % at τ ln 10; a response
    that settles within a beat or two is too short for a rate fit)."""
    tau = r.get("tau_beats")
    if tau is not None and math.isfinite(tau) and tau > 0:
        return float(tau), "tau_beats"
    rho = r.get("rate")
    if rho is not None and math.isfinite(rho) and 0.0 < rho < 1.0:
        return -1.0 / math.log(rho), "rate"
    b90 = r.get("beats_to_90")
    if b90 is not None and math.isfinite(b90) and b90 > 0:
        return float(b90) / math.log(10.0), "beats_to_90"
    return None, ""


SUBSTEPS_PER_BEAT = 4  # the envs' solver substeps per beat (solver_dt = 0.25 T): the fit uses the same updates


def predict_U_beat(table, H_b: float, lnFm_a: float, lnFm_b: float, tau: float, n_beats: int,
                   substeps: int = SUBSTEPS_PER_BEAT) -> np.ndarray:
    """The model's cycle-mean U [λ/T] of beats 1..n after a switch whose
    hidden state starts at ln Fm_a and relaxes toward ln Fm_b at height H_b,
    with ``substeps`` updates per beat as the envs take them: each substep
    reads U over its own phase window at its midpoint φ (module docstring),
    and a beat's U is the mean of its substeps."""
    n = int(substeps)
    t_mid = (np.arange(n_beats * n, dtype=float) + 0.5) / n  # [T] substep midpoints
    phi_mid = lnFm_b + (lnFm_a - lnFm_b) * np.exp(-t_mid / tau)
    U_t = table.interpolate("U_t", H=np.full(t_mid.size, H_b), Fm=np.exp(phi_mid))  # (substeps, phases)
    # substep j reads the mean of U over its window [j/n, (j+1)/n) of the beat, as the envs do
    W = np.stack([phase_weights(table.phases, j / n, 1.0 / n) for j in range(n)])  # (n, phases)
    per_sub = np.einsum("bjp,jp->bj", U_t.reshape(n_beats, n, -1), W)
    return per_sub.mean(axis=1)


def _inside(table, r: dict) -> bool:
    (F0, F1), (H0, H1) = table.bounds("Fm"), table.bounds("H")
    return all(F0 <= r[k] <= F1 for k in ("Fm_a", "Fm_b")) and H0 <= r["H_b"] <= H1


def _fit_row_tau(table, r: dict) -> float | None:
    """τ fitted to the row's U_beat through ``table`` (None when the row
    lies outside the table or has no finite record)."""
    from scipy.optimize import minimize_scalar

    U = np.asarray(r["U_beat"], float)
    if U.size < 1 or not np.all(np.isfinite(U)) or not _inside(table, r):
        return None
    la, lb = math.log(r["Fm_a"]), math.log(r["Fm_b"])

    def loss(ltau):
        return float(np.sum((predict_U_beat(table, r["H_b"], la, lb, math.exp(ltau), U.size) - U) ** 2))

    res = minimize_scalar(loss, bounds=(math.log(0.05), math.log(500.0)), method="bounded",
                          options={"xatol": 1e-6})
    return float(math.exp(res.x)) if res.success else None


def fit_rates(rows, table=None, *, source: str = "") -> RelaxationRates:
    """Relaxation times per direction from step-response rows (module
    docstring, "Calibration").  ``rows``: the rows, or a loaded table (dict
    with "rows").  With ``table`` (a StiffnessMap) τ is fitted per row to
    ``U_beat``; without, it is the row's ``tau_beats`` (or −1/ln ``rate``)."""
    if isinstance(rows, dict):
        source = source or rows.get("path", "")
        rows = rows["rows"]
    per: dict = {d: {} for d in DIRECTIONS}
    used, skipped = [], []
    for i, r in enumerate(rows):
        tau = _fit_row_tau(table, r) if table is not None else None
        how = "least squares on U_beat" if tau is not None else ""
        if tau is None:
            tau, how = _row_tau(r)
        if tau is None:
            skipped.append({"row": i, "why": "no decay to fit (no tau_beats, rate outside (0, 1), no beats_to_90)"})
            continue
        key = round(math.log(float(r["Fm_b"])), 9)
        per[r["direction"]].setdefault(key, []).append(math.log(tau))
        used.append({"row": i, "kind": r["kind"], "direction": r["direction"], "Fm_b": r["Fm_b"], "H_b": r["H_b"],
                     "tau_beats": tau, "from": how, "tau_beats_row": r.get("tau_beats")})
    lnFm, tau = {}, {}
    for d in DIRECTIONS:
        ks = sorted(per[d])
        lnFm[d] = ks
        tau[d] = [math.exp(float(np.mean(per[d][k]))) for k in ks]
    return RelaxationRates(lnFm, tau, source=source,
                           method="least squares on U_beat through the steady table (rows inside it), else the "
                                  "rows' tau_beats / rate / beats_to_90" if table is not None
                           else "the rows' tau_beats, else -1/ln rate, else beats_to_90 / ln 10", rows=used,
                           skipped=skipped)


class HairModel:
    """The hidden-state dynamics and the table lookups, batched over envs.

    ``model="transient"`` relaxes φ = ln Fm_eff with ``rates``;
    ``"quasistatic"`` sets φ = φ* at once.  Stateless: the caller keeps φ
    (a float or an array, one per env).
    """

    def __init__(self, table, model: str = "transient", rates: RelaxationRates | None = None):
        if model not in MODELS:
            raise ValueError(f"model={model!r} is not one of {MODELS}")
        if model == "transient" and rates is None:
            raise ValueError("the transient model needs relaxation rates (fit_rates)")
        self.table = table
        self.model = model
        self.rates = rates if model == "transient" else None
        self.lnFm_lo = float(table.lnFm[0])
        self.lnFm_hi = float(table.lnFm[-1])

    def target(self, lnFm_material):
        """φ*: the material's ln Fm, floored at the table's lowest Fm (below
        it the hairs are rigid to the table's resolution, e.g. small H at
        fixed material)."""
        return np.maximum(lnFm_material, self.lnFm_lo) if isinstance(lnFm_material, np.ndarray) \
            else max(lnFm_material, self.lnFm_lo)

    def relax(self, phi, phi_target, dt: float):
        """(φ at the step's midpoint, φ at its end) after dt [T] toward
        φ_target (module docstring)."""
        if self.rates is None:
            return phi_target, phi_target
        if isinstance(phi, np.ndarray) or isinstance(phi_target, np.ndarray):
            phi = np.asarray(phi, float)
            soft = phi_target > phi
            tau = np.where(soft, self.rates.tau_at("softening", phi_target),
                           self.rates.tau_at("stiffening", phi_target))
            d = phi - phi_target
            return phi_target + d * np.exp(-0.5 * dt / tau), phi_target + d * np.exp(-dt / tau)
        e = math.exp(-0.5 * dt / self.rates.tau_scalar(phi_target > phi, phi_target))
        d = (phi - phi_target) * e
        return phi_target + d, phi_target + d * e


__all__ = ["HairModel", "RelaxationRates", "fit_rates", "load_step_response", "predict_U_beat", "STEP_RESPONSE",
           "STEP_RESPONSE_FORMAT", "MODELS", "DIRECTIONS"]
