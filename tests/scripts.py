"""Load a file of ``scripts/`` as a module, for the tests that drive a script's ``main``."""
import importlib.util
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name: str):
    """``scripts/<name>.py`` as a module named ``name``, registered in
    ``sys.modules`` (a script whose workers Dask or multiprocessing pickle by
    module name needs that)."""
    if str(SCRIPTS) not in sys.path:
        sys.path.append(str(SCRIPTS))  # a script imports its helpers (_common, _workers) from beside it
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
