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
