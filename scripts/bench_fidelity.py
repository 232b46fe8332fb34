"""The fidelity ladder's speed/accuracy benchmark: a thin wrapper over
``flagenv bench`` (same flags).

    python scripts/bench_fidelity.py --quick --out runs/bench_quick
    python scripts/bench_fidelity.py --dask tcp://scheduler:8786
"""
import sys

from _common import ROOT  # noqa: F401  (puts the repo on sys.path)
from flagenv.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
