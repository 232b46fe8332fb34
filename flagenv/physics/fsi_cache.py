"""A cache of settled periodic FSI states (issue 10, section 3): the
environments start from the steady gait at given (H, Fm) without marching
from straight hairs every time.

The settled state at beat phase 0 is solved once by ``FlexibleFSI.cycle()``
(the periodic fixed point, ``flagenv.physics.periodic``) and kept in an
in-memory LRU keyed by the swimmer (so H), Fm, the steps per beat and every
solver option; with ``cache_dir`` (or the environment variable
FLAGENV_FSI_CACHE) also as a pickle on disk, whose stored key is checked on
load.  Callers get copies and may advance them freely.
"""
from __future__ import annotations

import collections
import hashlib
import os
import pickle
from pathlib import Path

from .fsi import STEPS_PER_CYCLE, FlexibleFSI

CACHE_VERSION = 2  # bump when the solver's numbers change (2: BDF2, root-frame velocities, Hermite load)
LRU_SIZE = 64
_LRU: "collections.OrderedDict[tuple, tuple]" = collections.OrderedDict()
CACHE_ENV = "FLAGENV_FSI_CACHE"  # a directory for the on-disk cache (optional)


def _cache_key(params, Fm, steps_per_cycle, options):
    return (CACHE_VERSION, params, float(Fm), int(steps_per_cycle), tuple(sorted(options.items())))


def clear_cache():
    """Empty the in-memory cache (the on-disk one is left alone)."""
    _LRU.clear()


def settled_state(params, Fm, steps_per_cycle: int = STEPS_PER_CYCLE, *, cache_dir=None, use_cache: bool = True, **options):
    """The settled periodic state (``FSIState``) at beat phase 0 for
    (params, Fm), and the summary of its solve (dict: U [λ/T], power,
    beats, state_residual, leading_eigenvalue, settling_beats), cached as
    the module docstring says.  ``options`` are FlexibleFSI keywords."""
    key = _cache_key(params, Fm, steps_per_cycle, options)
    if use_cache and key in _LRU:
        _LRU.move_to_end(key)
        st, info = _LRU[key]
        return st.copy(), dict(info)
    cache_dir = cache_dir if cache_dir is not None else os.environ.get(CACHE_ENV)
    path = None
    if use_cache and cache_dir:
        digest = hashlib.sha256(repr(key).encode()).hexdigest()[:32]
        path = Path(cache_dir) / f"fsi_settled_{digest}.pkl"
        if path.exists():
            with open(path, "rb") as fh:
                got_key, st, info = pickle.load(fh)
            if got_key == key:
                _remember(key, st, info)
                return st.copy(), dict(info)
    fsi = FlexibleFSI(params, Fm, steps_per_cycle, **{**options, "cycle_method": "periodic"})
    res = fsi.cycle()
    st = res.state
    info = {"U": res.U, "power": res.power, **{k: res.counters[k] for k in ("beats", "state_residual", "leading_eigenvalue", "settling_beats")}}
    if use_cache:
        _remember(key, st, info)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            with open(tmp, "wb") as fh:
                pickle.dump((key, st, info), fh)
            os.replace(tmp, path)
    return st.copy(), dict(info)


def _remember(key, st, info):
    _LRU[key] = (st.copy(), dict(info))
    _LRU.move_to_end(key)
    while len(_LRU) > LRU_SIZE:
        _LRU.popitem(last=False)


def settled_solver(params, Fm, steps_per_cycle: int = STEPS_PER_CYCLE, *, cache_dir=None, **options) -> FlexibleFSI:
    """A FlexibleFSI whose state is the settled periodic state at (params,
    Fm) at beat phase 0 (``settled_state``)."""
    st, _ = settled_state(params, Fm, steps_per_cycle, cache_dir=cache_dir, **options)
    fsi = FlexibleFSI(params, Fm, steps_per_cycle, **options)
    fsi.set_state(st)
    return fsi
