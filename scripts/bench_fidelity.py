"""The fidelity ladder's speed/accuracy benchmark: a thin wrapper over
``flagenv bench`` (same flags).

    python scripts/bench_fidelity.py --quick --out runs/bench_quick
    python scripts/bench_fidelity.py --dask tcp://scheduler:8786

``--plot-only`` redraws the Pareto plot from saved rows without rerunning the
bench (by default the shipped flagenv/fidelity/data/fidelity_bench.json into
docs/figures/fidelity_pareto.png):

    python scripts/bench_fidelity.py --plot-only
    python scripts/bench_fidelity.py --plot-only runs/bench/bench.json --png runs/bench/pareto.png
"""
import argparse
import json
import sys

from _common import FIG_DIR, ROOT
from flagenv.cli import main
from flagenv.fidelity.bench import pareto_plot

SHIPPED = ROOT / "flagenv" / "fidelity" / "data" / "fidelity_bench.json"


def plot_only(argv) -> int:
    ap = argparse.ArgumentParser(prog="bench_fidelity.py --plot-only")
    ap.add_argument("--plot-only", nargs="?", const=str(SHIPPED), metavar="JSON", required=True,
                    help="bench JSON with a 'rows' list (default: the shipped one)")
    ap.add_argument("--png", default=str(FIG_DIR / "fidelity_pareto.png"), help="output image")
    args = ap.parse_args(argv)
    with open(args.plot_only) as fh:
        rows = json.load(fh)["rows"]
    pareto_plot(rows, args.png)
    print(f"wrote {args.png} from {args.plot_only} ({len(rows)} rows)")
    return 0


if __name__ == "__main__":
    argv = sys.argv[1:]
    if any(a == "--plot-only" or a.startswith("--plot-only=") for a in argv):
        sys.exit(plot_only(argv))
    sys.exit(main(["bench", *argv]))
