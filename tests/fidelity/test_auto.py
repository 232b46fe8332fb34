"""fidelity="auto" on the shipped bench results (flagenv/fidelity/data/fidelity_bench.json)."""
from flagenv.fidelity.auto import choose_fidelity
from flagenv.physics import SwimmerParams


def test_shipped_bench_drives_auto_sensibly():
    rigid = SwimmerParams(H=0.125, Nm=16)
    assert choose_fidelity(rigid, tolerance=0.01).fidelity == "surrogate"
    floppy = SwimmerParams(A=0.1, H=0.125, Nm=8)
    pick = choose_fidelity(floppy, Fm=2.0, tolerance=0.05)
    assert pick.fidelity == "fsi" and pick.scene == "Fm=2"  # every rigid rung has the wrong sign there
    sparse = SwimmerParams(H=0.125, Nm=4)
    assert choose_fidelity(sparse, tolerance=0.5).fidelity != "rft"  # RFT's sign is wrong at Nm = 4


def test_shipped_bench_keeps_channel_scenes_apart():
    from flagenv.fidelity.auto import BENCH_DATA, choose_auto
    import json

    rows = json.load(open(BENCH_DATA))["rows"]
    chan = [r for r in rows if r.get("W") is not None]
    assert chan, "the shipped bench has channel rows"
    # near a wall, ignoring the walls costs more than any tolerance auto would accept by default
    near = [r for r in chan if r["label"] == "free space" and r["W"] / 2 - abs(r["y0"]) < 0.5 and r["H"] > 0]
    assert near and all(r["rel_err"] > 0.05 for r in near)
    p = SwimmerParams(H=0.125, Nm=16, mode="free", domain="channel", W=2.0, y0=0.55)
    for tol in (0.5, 0.05, 0.001):
        pick = choose_fidelity(p, tolerance=tol)
        assert pick.fidelity == "bem" and pick.scene.startswith("channel")
        assert all(c[1] != "free space" for c in pick.candidates)
    assert choose_auto(p, {})[0] == "bem"
    # a free-space swimmer is never matched to a channel scene
    assert not choose_fidelity(SwimmerParams(H=0.125, Nm=16), tolerance=0.05).scene.startswith("channel")
