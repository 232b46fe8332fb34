"""The machinery shared by the table builders (``channel_map``,
``stiffness_map``): a JSON-lines point store that lets an interrupted build
resume, a Dask runner that solves the pending points and appends each one to
the store as it arrives (with a progress bar), and the git commit for the
provenance.

A store is a text file: its first line is a header ``{"format": ...,
"fixed": {...}}`` naming the store format and the swimmer parameters held
fixed over the table; every further line is one finished point, a JSON object
with a ``"point"`` dict over the table's axes.  A store made for other fixed
parameters is refused (it would mix two swimmers); a line cut short by an
interrupt is ignored (that point is solved again).

Importable without dask (it is imported only when a point is left to solve).
"""
from __future__ import annotations

import json
import os
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Sequence


def point_key(point: dict, axes: Sequence[str]) -> tuple:
    """The store's key of a point: its coordinates along ``axes``, rounded
    to 1e-10 (so that a grid rebuilt from the same spec finds its points)."""
    return tuple(round(float(point[k]), 10) for k in axes)


def canonical(obj):
    """``obj`` as JSON would give it back (tuples become lists, ...)."""
    return json.loads(json.dumps(obj))


def read_store(path, fixed: dict, store_format: str, axes: Sequence[str]) -> dict:
    """Finished points in the store at ``path``: key -> result (empty when
    the file does not exist).  Refuses a store of another format or for
    other fixed parameters."""
    path = Path(path)
    done: dict = {}
    if not path.exists():
        return done
    with open(path) as fh:
        lines = [ln for ln in fh if ln.strip()]
    if not lines:
        return done
    head = json.loads(lines[0])
    if head.get("format") != store_format or head.get("fixed") != canonical(fixed):
        raise ValueError(f"{path}: a point store for other parameters ({head.get('fixed')}), not {fixed}; "
                         "use another --store")
    for ln in lines[1:]:
        try:
            r = json.loads(ln)
        except json.JSONDecodeError:  # a line cut by an interrupt: that point is solved again
            continue
        done[point_key(r["point"], axes)] = r
    return done


@contextmanager
def dask_client(client=None, n_workers: int | None = None):
    """A Dask client for the duration of a ``with``: None starts a
    LocalCluster with ``n_workers`` (default one per core) single-threaded
    worker processes, closed at the end; a string is a scheduler address
    (the client is closed at the end, the cluster is left running); a
    ``distributed.Client`` is used as it is and left open."""
    from dask.distributed import Client, LocalCluster

    if client is not None and not isinstance(client, str):
        yield client
        return
    cluster = None
    if client is None:
        cluster = LocalCluster(n_workers=int(n_workers or os.cpu_count() or 1), threads_per_worker=1,
                               dashboard_address=None)
        c = Client(cluster)
    else:
        c = Client(client)
    try:
        yield c
    finally:
        c.close()
        if cluster is not None:
            cluster.close()


def solve_points(points, fixed: dict, solve: Callable[[dict, dict], dict], *, axes: Sequence[str],
                 store_format: str, client=None, store=None, progress: bool = True, desc: str = "points",
                 max_points: int | None = None) -> tuple[dict, dict]:
    """Solve ``points`` (dicts over ``axes``) by ``solve(fixed, point)`` (a
    plain picklable function returning a JSON-able dict with ``"point"``) on
    a Dask client: None starts a LocalCluster with one single-threaded worker
    per core, a string is a scheduler address.  With ``store`` (a path),
    finished points are read from it and skipped, and each new one is
    appended as it arrives.  ``max_points`` stops after that many new solves
    (an interrupted build, for tests).

    Returns (key -> result, stats {"reused", "computed", "wall_s"})."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    fixed = canonical(fixed)
    done = read_store(store, fixed, store_format, axes) if store is not None else {}
    wanted = {point_key(p, axes): p for p in points}
    have = {k: done[k] for k in wanted if k in done}
    pending = [p for k, p in wanted.items() if k not in done]
    if max_points is not None:
        pending = pending[:max_points]
    stats = {"reused": len(have), "computed": 0}
    if store is not None:
        Path(store).parent.mkdir(parents=True, exist_ok=True)
        if not Path(store).exists() or Path(store).stat().st_size == 0:
            with open(store, "w") as fh:
                fh.write(json.dumps({"format": store_format, "fixed": fixed}) + "\n")
    if pending:
        from dask.distributed import as_completed

        with dask_client(client) as client:
            futs = client.map(solve, [fixed] * len(pending), pending, pure=False)
            bar = tqdm(total=len(wanted), initial=len(have), disable=not progress, desc=desc)
            for fut in as_completed(futs):
                r = fut.result()
                have[point_key(r["point"], axes)] = r
                stats["computed"] += 1
                if store is not None:
                    with open(store, "a") as fh:
                        fh.write(json.dumps(r) + "\n")
                        fh.flush()
                bar.update(1)
            bar.close()
    stats["wall_s"] = time.perf_counter() - t0
    return have, stats


def parse_axis(spec: str) -> tuple[float, float, int]:
    """A grid axis from the command line, "start:stop:count"."""
    try:
        a, b, n = spec.split(":")
        return (float(a), float(b), int(n))
    except ValueError:
        raise ValueError(f"axis {spec!r}: expected start:stop:count, e.g. 0:0.125:5") from None


def format_axis(axis) -> str:
    """Inverse of ``parse_axis`` (for argparse defaults)."""
    return f"{axis[0]:g}:{axis[1]:g}:{axis[2]}"


def git_commit() -> str:
    """HEAD of the checkout the package runs from ("unknown" outside git)."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parents[2],
                              capture_output=True, text=True, check=True).stdout.strip()
    except Exception:
        return "unknown"


def package_tree_clean() -> bool | None:
    """Whether flagenv/ in the checkout equals HEAD (None outside git): a
    table built from a dirty tree is not reproducible from its commit."""
    try:
        return subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "flagenv"],
                              cwd=Path(__file__).resolve().parents[2], capture_output=True).returncode == 0
    except Exception:
        return None


__all__ = ["point_key", "canonical", "read_store", "solve_points", "git_commit", "package_tree_clean"]
