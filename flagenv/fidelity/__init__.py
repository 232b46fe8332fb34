"""flagenv.fidelity: the fidelity ladder over the physics core.

One interface over every rung, ``make_solver(params, fidelity)`` (``solve.py``),
with the reduced models that live only here: resistive-force theory
(``rft.py``), envelope theory (``envelope.py``), the tabulated cycle surrogate
(``surrogate.py``, ``surrogate_solver.py``), the benchmark that measures the
trade (``bench.py``) and ``fidelity="auto"`` that reads it (``auto.py``).

Layering: ``flagenv.physics`` <- ``flagenv.fidelity`` <- ``flagenv.envs`` <-
``agents``; this package imports the physics core and never gymnasium.
"""
from .solve import FIDELITIES, make_solver, swimming_velocity

__all__ = ["FIDELITIES", "make_solver", "swimming_velocity"]
