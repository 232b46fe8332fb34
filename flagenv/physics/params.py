"""Swimmer parameters and their validation.

Units throughout the physics core: lengths in wavelengths λ, times in beat
periods T, viscosity μ = 1.  Velocities are then in units of the wave speed
c = λ/T and forces per unit depth in μλ/T.  ``flagenv.physics.units``
converts to SI at the edges.

Dimensionless groups (paper, section "Dimensional analysis"):

* A* = A/λ   wave amplitude
* L* = L/λ   flagellum length
* H* = H/λ   mastigoneme height (each side of the flagellum; the two rows
             may differ, H_top above and H_bottom below)
* Nm = λ/ΔS  mastigonemes per wavelength
* Fm = 12 μ k A ω H³ / (E h³)   flexibility number (flexible hairs only)
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

MODES = ("paper", "free")
H_MIN = 1e-4  # [λ] shortest mastigoneme resolved (hair elements must have length)
DOMAINS = ("finite", "periodic", "channel")
CHANNEL_KEYS = ("W", "y0", "theta", "channel_length")  # only with domain="channel"
ROW_KEYS = ("H_top", "H_bottom")  # per-row heights; None = "same as H"


def required_n_per_hair(H: float, Nm: int) -> int:
    """Fewest elements per hair side whose longest element (the one at the
    root, length H sin(π/2n) with the tip-graded spacing of
    ``geometry.hair_node_distances``) is no longer than the hair spacing λ/Nm."""
    if not (0 < H < math.inf and Nm > 0):  # no hairs, or an H that SwimmerParams refuses
        return 1
    ratio = min(1.0, (1.0 / Nm) / H)
    return max(1, math.ceil(0.5 * math.pi / math.asin(ratio) - 1e-9))


def default_n_per_hair(H: float, Nm: int) -> int:
    """The default resolution along a hair: 4 elements, or more where the
    hair spacing demands it."""
    return max(4, required_n_per_hair(H, Nm))


def check_range(name: str, value: float, lo: float, hi: float, *, lo_open: bool = False) -> None:
    """A real number in [lo, hi] (or (lo, hi]); nan and ±inf never are."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    bad_lo = value <= lo if lo_open else value < lo
    if not math.isfinite(value) or bad_lo or value > hi:
        lb = "(" if lo_open else "["
        raise ValueError(f"{name}={value!r} is outside the allowed range {lb}{lo}, {hi}]")


def check_int(name: str, value: int, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and value.is_integer():
            raise ValueError(f"{name} must be an integer, got float {value!r}")
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < lo or value > hi:
        raise ValueError(f"{name}={value!r} is outside the allowed range [{lo}, {hi}]")


@dataclass(frozen=True)
class SwimmerParams:
    """A flagellum with (optionally) rigid mastigonemes, and its discretisation.

    Physical parameters (dimensionless, see module docstring):
        A: wave amplitude A* [λ], 0 < A <= 0.25.
        L: flagellum length L* [λ].  In the periodic domain L is the period
           and must be a whole number of wavelengths.
        H: mastigoneme height H* [λ] on each side; 0 means a smooth flagellum.
            H sets both rows at once.  For a swimmer whose rows differ, H is
            the taller row's height (it sizes the mesh and the body's extent).
        H_top, H_bottom: the height [λ] of the upper row (s > 0, the side of
            the body frame's +y normal) and of the lower row (s < 0).  None
            (default) means "same as H".  A row may be 0: no hairs on that
            side.  Rules, so that every swimmer has one spelling:
            * equal rows are stored as H alone (H_top = H_bottom = None), so
              SwimmerParams(H_top=h, H_bottom=h) == SwimmerParams(H=h), and a
              symmetric swimmer's repr, as_dict and hash are what they were
              before the rows existed;
            * with one row given, the other row is H (SwimmerParams(H=0.125,
              Nm=16, H_bottom=0): hairs above only); with both given, H must
              be 0 or the taller row's height, else it is refused as
              ambiguous;
            * unequal rows are stored with both heights and H = the taller;
            * ``replace(H=x)`` sets both rows (the swimmer becomes
              symmetric); ``replace(H_top=y)`` keeps the other row.
        Nm: mastigonemes per wavelength (per side pair), at least 1 when
            H > 0 (H > 0 with Nm = 0 is refused, not read as smooth); with
            H = 0 it is ignored.
        mode: "paper" (material points move in y only, free x-translation with
            the x-force balanced) or "free" (force- and torque-free rigid-body
            motion of the body-frame shape).
        domain: "finite" (free space), "periodic" (infinite flagellum of
            period L with the periodic Stokeslet) or "channel" (between two
            no-slip walls, ``flagenv.physics.channel``).

    Channel (domain="channel" only; the walls are at rest in the lab frame):
        W: channel width [λ], walls at y = ±W/2.
        y0: lateral offset of the swimmer's reference point (X = L/2 on the
            wave's axis) from the centre line [λ].
        theta: angle of the body axis to the channel axis [rad], |θ| ≤ π.
        channel_length: None (default) for closed ends: no net flux, the
            swimmer holds a pressure drop (the long-channel limit); or the
            length ℓ_ch [λ] of an open channel between two reservoirs at
            equal pressure, through which the swimmer pumps a flux.
        Whether the swimmer fits (W wider than it, no wall crossed at any
        phase of the beat, hairs included) is checked by
        ``channel.check_fit``, which needs the beat's geometry.

    Resolution:
        n_per_wavelength: flagellum elements per wavelength.
        n_per_hair: elements along each hair (each side).
        phases: phases per beat cycle used for cycle averages.

    Fluid:
        log_length: the length ℓ [λ] inside the Stokeslet's logarithm,
            -ln(R/ℓ), in the finite domain: the distance at which a net force
            leaves the fluid at rest (2D Stokes paradox).  With zero net force
            (free mode) it drops out.  In paper mode the y-force is not
            balanced and U depends on ℓ weakly (H* = 1/8, L* = 1: U changes
            by 4 % from ℓ = λ to 10 λ and by 1 % from 10 λ to 100 λ).  ℓ = λ
            would put a flagellum of L* ≈ 4 on the single layer's degenerate
            scale (logarithmic capacity = ℓ, L*/4 for a segment), where the
            system is singular; the default 10 λ keeps every allowed body
            well clear of it.
    """

    A: float = 0.05
    L: float = 1.0
    H: float = 0.0
    Nm: int = 0
    mode: str = "paper"
    domain: str = "finite"
    n_per_wavelength: int = 64
    n_per_hair: int = 4
    phases: int = 32
    log_length: float = 10.0
    W: float | None = None
    y0: float = 0.0
    theta: float = 0.0
    channel_length: float | None = None
    # per-row heights [λ]: None = "same as H".  Left out of the hash (and of
    # repr/as_dict when None) so that symmetric swimmers key caches as before.
    H_top: float | None = field(default=None, hash=False)
    H_bottom: float | None = field(default=None, hash=False)

    def __post_init__(self) -> None:
        check_range("A", self.A, 0.0, 0.25, lo_open=True)
        check_range("L", self.L, 0.0, 20.0, lo_open=True)
        check_range("H", self.H, 0.0, 1.0)
        self._resolve_rows()
        check_int("Nm", self.Nm, 0, 256)
        if self.mode not in MODES:
            raise ValueError(f"mode={self.mode!r} is not one of {MODES}")
        if self.domain not in DOMAINS:
            raise ValueError(f"domain={self.domain!r} is not one of {DOMAINS}")
        check_int("n_per_wavelength", self.n_per_wavelength, 4, 4096)
        check_int("n_per_hair", self.n_per_hair, 1, 256)
        check_int("phases", self.phases, 1, 100000)
        # store plain Python scalars so that parameters compare, hash and
        # serialise (JSON) the same whatever numpy type they came in as
        for name in ("A", "L", "H", "log_length"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("Nm", "n_per_wavelength", "n_per_hair", "phases"):
            object.__setattr__(self, name, int(getattr(self, name)))
        check_range("log_length", self.log_length, 0.0, 1e6, lo_open=True)
        self._check_channel()
        extent = self.L + 2.0 * self.H + 2.0 * self.A if self.rows_symmetric else \
            self.L + self.H_top + self.H_bottom + 2.0 * self.A
        if self.domain == "finite" and self.log_length < extent / 2.0:
            raise ValueError(
                f"log_length={self.log_length!r} must be at least half the body's extent ({extent / 2:.3g} λ) "
                "to stay clear of the single layer's degenerate scale"
            )
        if self.domain == "periodic" and abs(self.L - round(self.L)) > 1e-12:
            raise ValueError(f"L={self.L!r}: the periodic domain needs a whole number of wavelengths")
        # A chord of the wave must resolve its curvature: the sagitta error of a
        # straight element on y = A sin(kx) is ~ A k² h² / 8.  Demand that the
        # element length h = 1/n is below a quarter of the local radius of
        # curvature at the crest, 1/(A k²).
        k = 2.0 * math.pi
        h = 1.0 / self.n_per_wavelength
        if h * self.A * k * k > 0.25:
            n_min = math.ceil(4.0 * self.A * k * k)
            raise ValueError(
                f"n_per_wavelength={self.n_per_wavelength} is too coarse for A={self.A}: "
                f"need n_per_wavelength >= {n_min} (element length below a quarter of the crest's radius of curvature)"
            )
        for name, value in self.row_items():
            if 0.0 < value < H_MIN:
                raise ValueError(f"{name}={value!r} must be 0 (smooth) or at least {H_MIN} λ")
        if self.H > 0.0 and self.Nm == 0:
            raise ValueError(
                f"{self.heights_text()} with Nm=0: hairs of height H > 0 need Nm in [1, 256] per wavelength "
                "(for the smooth flagellum give H=0)"
            )
        if self.has_hairs:
            n_hairs = self.Nm * self.L
            if self.domain == "periodic" and abs(n_hairs - round(n_hairs)) > 1e-9:
                raise ValueError(
                    f"Nm*L={n_hairs!r} must be a whole number in the periodic domain (Nm={self.Nm}, L={self.L})"
                )
            if math.floor(n_hairs + 1e-9) < 1:
                raise ValueError(f"Nm*L={n_hairs!r} leaves no room for a mastigoneme (Nm={self.Nm}, L={self.L})")

    def _resolve_rows(self) -> None:
        """Canonical form of (H, H_top, H_bottom); see the class docstring."""
        top, bot = self.H_top, self.H_bottom
        if top is None and bot is None:
            return
        for name, value in (("H_top", top), ("H_bottom", bot)):
            if value is not None:
                check_range(name, value, 0.0, 1.0)
        top = float(self.H if top is None else top)
        bot = float(self.H if bot is None else bot)
        if self.H_top is not None and self.H_bottom is not None and self.H not in (0.0, max(top, bot)):
            raise ValueError(f"H={self.H!r} is ambiguous with H_top={top!r} and H_bottom={bot!r}: give H=0 or the "
                             "taller row's height, or only the row heights")
        if top == bot:  # equal rows: the symmetric swimmer, spelt with H alone
            object.__setattr__(self, "H", top)
            object.__setattr__(self, "H_top", None)
            object.__setattr__(self, "H_bottom", None)
            return
        object.__setattr__(self, "H", max(top, bot))
        object.__setattr__(self, "H_top", top)
        object.__setattr__(self, "H_bottom", bot)

    @property
    def rows_symmetric(self) -> bool:
        """True when both rows have the same height (stored as H alone)."""
        return self.H_top is None

    @property
    def h_top(self) -> float:
        """Height of the upper row (s > 0) [λ], resolved (H when equal)."""
        return self.H if self.H_top is None else self.H_top

    @property
    def h_bottom(self) -> float:
        """Height of the lower row (s < 0) [λ], resolved (H when equal)."""
        return self.H if self.H_bottom is None else self.H_bottom

    @property
    def row_heights(self) -> tuple[float, float]:
        """(upper, lower) row heights [λ]; side 0 and side 1 of the mesh."""
        return self.h_top, self.h_bottom

    def row_items(self) -> list[tuple[str, float]]:
        """[(name, height)] of the rows, named as the user spells them: [("H", H)]
        for a symmetric swimmer, else [("H_top", ..), ("H_bottom", ..)]."""
        if self.rows_symmetric:
            return [("H", self.H)]
        return [("H_top", self.H_top), ("H_bottom", self.H_bottom)]

    def heights_text(self) -> str:
        """"H=0.125" or "H_top=0.125, H_bottom=0.0", for messages."""
        return ", ".join(f"{k}={v!r}" for k, v in self.row_items())

    def require_symmetric_rows(self, what: str) -> None:
        """Raise a one-line ValueError if the rows differ; ``what`` names the
        model that cannot take unequal rows (e.g. "the FSI")."""
        if not self.rows_symmetric:
            raise ValueError(f"H_top={self.H_top!r}, H_bottom={self.H_bottom!r}: {what} needs equal rows "
                             "(give H only); unequal rows run with fidelity 'bem', 'rft' or 'fsi'")

    def _check_channel(self) -> None:
        if self.domain != "channel":
            given = [k for k in CHANNEL_KEYS if getattr(self, k) not in (None, 0.0)]
            if given:
                raise ValueError(f"{', '.join(given)} given with domain={self.domain!r}, which has no walls "
                                 "(use domain='channel')")
            return
        if self.W is None:
            raise ValueError("domain='channel' needs the channel width W [λ]")
        check_range("W", self.W, 0.0, 1e3, lo_open=True)
        check_range("y0", self.y0, -0.5 * float(self.W), 0.5 * float(self.W))
        check_range("theta", self.theta, -math.pi, math.pi)
        for name in ("W", "y0", "theta"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.channel_length is not None:
            check_range("channel_length", self.channel_length, 0.0, 1e9, lo_open=True)
            object.__setattr__(self, "channel_length", float(self.channel_length))

    @property
    def has_hairs(self) -> bool:
        return self.H > 0.0 and self.Nm > 0

    @property
    def n_hairs(self) -> int:
        return int(math.floor(self.Nm * self.L + 1e-9)) if self.has_hairs else 0

    def check_hair_resolution(self) -> None:
        """Raise ValueError if hair elements are longer than the hair spacing.

        A hair element longer than the gap to the next hair cannot resolve
        the traction between them: the discrete single layer then loses
        positivity (negative dissipation).  Needed by the solvers with
        hydrodynamic interactions (bem, fsi), not by RFT.
        """
        if not self.has_hairs:
            return
        for name, value in self.row_items():  # each row with its own tip-graded mesh
            need = required_n_per_hair(value, self.Nm)
            if self.n_per_hair < need:
                raise ValueError(
                    f"n_per_hair={self.n_per_hair} is too coarse for {name}={value}, Nm={self.Nm}: hair elements "
                    f"must not be longer than the hair spacing λ/Nm; need n_per_hair >= {need}"
                )

    def smooth(self) -> "SwimmerParams":
        """The same swimmer with the mastigonemes removed (for U* = U/U_smooth)."""
        return dataclasses.replace(self, H=0.0, Nm=0, H_top=None, H_bottom=None)

    def replace(self, **changes) -> "SwimmerParams":
        """A copy with ``changes``.  H alone sets both rows; one row alone
        keeps the other row's height (class docstring)."""
        rows = [k for k in ROW_KEYS if k in changes]
        if "H" in changes and not rows:
            changes.update(H_top=None, H_bottom=None)
        elif rows and "H" not in changes:
            top = changes.get("H_top", self.h_top)
            bot = changes.get("H_bottom", self.h_bottom)
            top = self.H if top is None else top
            bot = self.H if bot is None else bot
            changes.update(H=0.0, H_top=top, H_bottom=bot)
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """The fields as a dict (JSON-ready); H_top and H_bottom only when the
        rows differ, so a symmetric swimmer's dict is unchanged."""
        d = dataclasses.asdict(self)
        for k in ROW_KEYS:
            if d[k] is None:
                del d[k]
        return d

    def __repr__(self) -> str:
        parts = [f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                 if not (f.name in ROW_KEYS and getattr(self, f.name) is None)]
        return f"{type(self).__name__}({', '.join(parts)})"
