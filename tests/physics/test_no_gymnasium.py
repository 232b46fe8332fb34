import subprocess
import sys

CODE = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('gymnasium', 'stable_baselines3', 'torch'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import flagenv.physics as fp
from flagenv.physics import RigidBEM, SwimmerParams
res = RigidBEM(SwimmerParams(phases=1, n_per_wavelength=16, A=0.02)).cycle()
assert res.U < 0
assert not any(m.split('.')[0] in ('gymnasium', 'torch') for m in sys.modules)
print('ok')
"""


def test_physics_imports_and_runs_without_gymnasium():
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
