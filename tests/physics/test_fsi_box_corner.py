"""The corner of the box (Fm <= 1e3, H* <= 0.25, Nm <= 16, A* <= 0.2) at the
CLI's resolution: each case's periodic-state solve ends with a finite
periodic gait, or stops at its beat budget with a finite last U and state
residual, or (a known failure, the reason in ``flex_reference``) with a
``DiscreteDragError``: one line that names the loss of positivity of the
discrete drag where the hair folds round the flagellum's end, the last
completed beat's U and state residual, and the remedy, whose wider
contact range is the next case (it converges in 24 beats,
docs/flexible.md).  Never NaN, never a non-converged result passed off,
never a bare Newton failure.  Slow: the budget below keeps each case within
about a minute on one core."""
import math

import pytest

from flagenv.physics.errors import BeatBudgetError, DiscreteDragError
from flagenv.physics.fsi import FlexibleFSI

from . import flex_reference as ref

BOX = ref.box_corner_cases()
BUDGET = 6  # beats: enough to pass the first case's failure (beat 3), a few minutes for all three


@pytest.mark.slow
@pytest.mark.parametrize("label,p,Fm,opts,known", BOX, ids=[c[0] for c in BOX])
def test_box_corner_is_periodic_or_stops_at_the_budget(label, p, Fm, opts, known):
    f = FlexibleFSI(p, Fm, max_beats=BUDGET, **opts)
    try:
        res = f.cycle()
    except BeatBudgetError as exc:
        res = exc.state["result"]
        assert not res.converged and res.cycles == BUDGET and res.counters["stopped_at_budget"]
        assert f"last U = {res.U:.6g}" in str(exc) and "\n" not in str(exc)
    except DiscreteDragError as exc:
        if known is None:
            raise
        # the known failure, named: the drag's loss of positivity on the end and the last hair, one line with
        # the last completed beat and the remedy (a Newton failure behind it, ``__cause__``)
        st, msg = exc.state, str(exc)
        assert st["beats"] >= 1 and math.isfinite(st["last_U"]) and math.isfinite(st["last_state_residual"])
        assert f"U = {st['last_U']:.6g}" in msg and f"state residual {st['last_state_residual']:.3g}" in msg
        assert "\n" not in msg and msg.startswith("the discrete drag is no longer positive at t=")
        assert st["lam_min"] < 0 < st["lam_max"] and "folds round the flagellum's end" in msg
        assert f"hair {p.n_hairs - 1}" in msg  # the last hair carries the mode
        assert st["remedy"] == {"n_per_wavelength": 2 * p.n_per_wavelength, "contact_delta": 2 * f.contact.delta}
        assert "Newton did not converge" in str(exc.__cause__)
        return
    else:
        assert res.converged and res.state_residual < f.state_tol
    assert known is None, f"{label} no longer fails: drop its known failure"
    for name in ("U", "V", "power", "state_residual"):
        assert math.isfinite(getattr(res, name)), name
    assert res.power > 0
