"""The bem fidelity of the 2-D envs (steer_model.BEMModel): the binned cache
and its agreement with the tables at their nodes."""
import math

import numpy as np
import pytest

from flagenv.envs.navigate import NavigateEnv
from flagenv.envs.steer_model import BEMModel, SurrogateModel


def test_free_space_bins_at_the_table_nodes_reproduce_the_table():
    """bem_dH = the free table's spacing (H_max/8): a bin centre is a table
    node, and the RigidBEM solve there is the table's node to round-off."""
    bem = BEMModel(walls="free")
    sur = SurrogateModel(walls="free")
    got = bem.velocity(0.125, 0.0, 0.3, 2.0)  # the pose does not matter in free space
    want = sur.velocity(0.125, 0.0, 0.0, 0.0)
    assert got[:4] == pytest.approx(want[:4], rel=1e-9, abs=1e-14)
    assert bem.solves == 1
    again = bem.velocity(0.125 - 0.004, 0.003, -0.5, -1.0)  # the same bin: a cache hit
    assert again == got and bem.solves == 1 and bem.hits == 1
    assert bem.stats()["bins"] == {"dH": 0.125 / 8, "dy": 0.05, "dtheta": 0.05}


def test_bin_keys_fold_the_heading():
    bem = BEMModel()
    assert bem.key(0.1, 0.0, 0.2, 0.1) == bem.key(0.1, 0.0, -0.2, 0.1 - math.pi)
    assert bem.key(0.1, 0.0, 0.2, 0.1) != bem.key(0.0, 0.1, 0.2, 0.1)
    with pytest.raises(ValueError, match="bem_dy"):
        BEMModel(dy=0.0)


@pytest.mark.slow
def test_bem_env_steps_and_agrees_with_the_surrogate():
    env = NavigateEnv(fidelity="bem", target=(4.0, 0.0))
    sur = NavigateEnv(target=(4.0, 0.0))
    pose = (2.0, 0.1, 0.2)
    for e in (env, sur):
        e.reset(seed=0, options={"start_pose": pose})
        e.H_top = e.cmd_top = e.H_max
        e.H_bot = e.cmd_bot = 0.0
    _, _, _, _, ib = env.step(np.array([2, 0]))
    _, _, _, _, is_ = sur.step(np.array([2, 0]))
    assert ib["fidelity"] == "bem" and env.model.solves >= 1
    # binned bem vs the interpolated map: within the map's and the bins' errors
    assert ib["Omega"] == pytest.approx(is_["Omega"], abs=3e-3)
    assert ib["U"] == pytest.approx(is_["U"], abs=3e-3)
