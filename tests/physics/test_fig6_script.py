"""scripts/fig6_flexible.py --from-json --recompute-failed: only the points
the JSON records as failed are solved again, and their new results replace
the NaN rows (in the sweep and the inset); the others stay as they were."""
import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

from flagenv.physics import SwimmerParams
from flagenv.physics.fsi import FlexibleFSI

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "fig6_flexible.py"


def _load():
    spec = importlib.util.spec_from_file_location("fig6_flexible", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # Dask pickles solve_point by module name
    spec.loader.exec_module(mod)
    return mod


def test_recompute_failed_replaces_only_the_failed_points(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from dask.distributed import Client, LocalCluster

    mod = _load()
    with pytest.raises(SystemExit):
        mod.main(["--recompute-failed"])  # needs --from-json
    # in-process Dask workers: worker processes could not import the script's solve_point by name
    real = mod.solve_points
    cluster = LocalCluster(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None)
    client = Client(cluster)
    monkeypatch.setattr(mod, "solve_points", lambda *a, **kw: real(*a, **{**kw, "client": client}))
    try:
        kept = {"H": 0.0625, "U": 0.0123, "Ustar": -0.1, "beats": 7}
        failed = {"H": 0.125, "U": float("nan"), "Ustar": float("nan"), "error": "ConvergenceError: (test)"}
        src = {"U_smooth": -0.1, "steps_per_cycle": 16, "mesh": "coarse", "Fm_reversal_lost": None,
               "sweep": {"0.1": [kept, failed]}, "inset": {"0.1": failed}}
        (tmp_path / "in.json").write_text(json.dumps(src))
        out = tmp_path / "out"
        mod.main(["--from-json", str(tmp_path / "in.json"), "--recompute-failed", "--out", str(out),
                  "--store", str(tmp_path / "store.jsonl"), "--snapshot-Fm", "0.1", "--steps-per-cycle", "16"])
        got = json.loads((out / "fig6_flexible.json").read_text())
        rows = got["sweep"]["0.1"]
        assert rows[0] == kept
        U = FlexibleFSI(SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3), 0.1,
                        steps_per_cycle=16).cycle().U
        assert math.isfinite(rows[1]["U"]) and rows[1]["U"] == pytest.approx(U, abs=1e-12)
        assert rows[1]["recomputed"] == "--recompute-failed" and "error" not in rows[1]
        assert rows[1]["Ustar"] == pytest.approx(U / -0.1, rel=1e-12)
        assert got["inset"]["0.1"]["U"] == rows[1]["U"]
        assert (tmp_path / "store_recomputed.jsonl").exists()
        assert (out / "fig6a_flexible.png").exists() and (out / "fig6b_flexible.png").exists()
    finally:
        client.close()
        cluster.close()
