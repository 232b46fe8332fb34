"""agents.protocol.run_protocol on Dask: the episodes equal the serial path's
bit for bit, in the same order, for heuristics and a trained run; a worker
killed mid-run loses no episode."""
import sys
import threading
import time

import math

import cloudpickle
import pytest

from agents import protocol
from agents.evaluate import controllers_for

ENV = "flagenv/Reach-v0"


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes: every controller crosses a pickle (cloudpickle) to reach them."""
    from dask.distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(c)
    yield client
    client.close()
    c.close()


def same(a, b) -> bool:
    """Equal to the bit, NaN equal to NaN (a time to goal of an episode that did not reach it)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and a == b


def test_same():
    assert same({"a": [1.0, float("nan")]}, {"a": [1.0, float("nan")]})
    assert not same({"a": [1.0, float("nan")]}, {"a": [1.0 + 2**-52, float("nan")]})
    assert not same({"a": 1.0, "b": 2}, {"b": 2, "a": 1.0})  # order counts
    assert not same([float("nan")], [0.0])


def _heuristics(names=("relay", "bang-bang", "random")):
    c = controllers_for(ENV, {})
    return {k: c[k] for k in names}


def test_dask_equals_serial_heuristics(cluster):
    ctrls = _heuristics()
    serial = protocol.run_protocol(ENV, ctrls, 3, {})
    dask = protocol.run_protocol(ENV, _heuristics(), 3, {}, dask=cluster)  # fresh copies: no shared state
    assert list(dask["episodes"]) == list(serial["episodes"])
    assert same(dask, serial)  # every float of every episode, in the same (name, run, seed) order
    assert all(e["steps"] > 1 for runs in dask["episodes"].values() for run in runs for e in run)


@pytest.mark.slow
def test_dask_equals_serial_oracle(cluster):
    """The dynamic-programming oracle (1 s an episode) and the relay, on a LocalCluster made by run_protocol."""
    ctrls = _heuristics(("oracle", "relay"))
    serial = protocol.run_protocol(ENV, ctrls, 3, {})
    dask = protocol.run_protocol(ENV, ctrls, 3, {}, dask="local", n_workers=2)
    assert same(dask, serial)


@pytest.mark.slow  # 9 s: training, and torch imported on the workers
def test_dask_equals_serial_trained_run(cluster, tmp_path):
    from agents.train import TrainedAgent, train

    cfg = train(ENV, "ppo", 256, tmp_path / "run", n_envs=2, eval_freq=10**9, save_freq=10**9, progress=False)
    agents = [TrainedAgent(tmp_path / "run"), TrainedAgent(tmp_path / "run")]
    ekw = protocol.eval_env_kwargs(agents[0], {})
    ctrls = {"ppo": agents, "relay": _heuristics()["relay"]}
    serial = protocol.run_protocol(ENV, ctrls, 2, ekw)
    dask = protocol.run_protocol(ENV, ctrls, 2, ekw, dask=cluster)
    assert same(dask, serial)
    assert cfg["num_timesteps"] >= 256


def test_bad_dask_argument():
    with pytest.raises(ValueError, match="scheduler address"):
        protocol.run_protocol(ENV, {"relay": _heuristics()["relay"]}, 1, {}, dask=3)


class SlowRelay:
    """The relay, 0.05 s a step (long enough to kill a worker mid-episode)."""

    def __init__(self, relay):
        self.relay = relay

    def reset(self, seed=None):
        self.relay.reset(seed)

    def act(self, env, obs=None):
        time.sleep(0.05)
        return self.relay.act(env, obs)


@pytest.mark.slow
def test_killed_worker_loses_no_episode():
    """One of two worker processes is killed while episodes run; its nanny
    restarts it, the scheduler reruns its tasks, and every episode comes
    back equal to the serial path's."""
    import os
    import signal

    from dask.distributed import Client, LocalCluster

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # SlowRelay travels by value
    ctrls = {"slow-relay": SlowRelay(_heuristics()["relay"])}
    serial = protocol.run_protocol(ENV, ctrls, 4, {})
    lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(lc)
    try:
        out = {}
        t = threading.Thread(target=lambda: out.update(r=protocol.run_protocol(ENV, ctrls, 4, {}, dask=client)))
        t.start()
        deadline = time.time() + 60
        while time.time() < deadline and not any(client.processing().values()):
            time.sleep(0.1)
        time.sleep(1.0)
        pids = client.run(os.getpid)
        victim = sorted(pids)[0]
        busy = client.processing()
        assert busy.get(victim), "the victim had no episode running"
        os.kill(pids[victim], signal.SIGKILL)
        t.join(timeout=300)
        assert not t.is_alive()
        assert pids[victim] not in client.run(os.getpid).values()  # it was killed (and restarted by its nanny)
        assert same(out["r"], serial)
    finally:
        client.close()
        lc.close()


def test_benchmark_1d_dask_paths():
    """--dask unset: the main table serial, the fsi transfer on a LocalCluster; 'none': serial; else both there."""
    from tests.scripts import load_script

    paths = load_script("benchmark_1d").dask_paths
    assert paths(None) == (None, "local")
    assert paths("none") == (None, None) and paths("None") == (None, None)
    assert paths("local") == ("local", "local")
    assert paths("tcp://10.0.0.1:8786") == ("tcp://10.0.0.1:8786",) * 2


@pytest.mark.slow
def test_benchmark_1d_transfer_on_dask_equals_serial(tmp_path):
    """The cut transfer (here to the quasi-static model) of the relay: the same gap table on a LocalCluster of 2
    workers as with --dask none."""
    import json

    from tests.scripts import load_script

    args = ["--action-mode", "stiffness", "--train-runs", "0", "--episodes", "2", "--reps", "50",
            "--transfer", "quasistatic", "--transfer-episodes", "2", "--transfer-max-steps", "5"]
    job = load_script("benchmark_1d")
    assert job.main(args + ["--out", str(tmp_path / "s"), "--dask", "none"]) == 0
    assert job.main(args + ["--out", str(tmp_path / "d"), "--dask-workers", "2"]) == 0
    s, d = (json.loads((tmp_path / k / "benchmark.json").read_text()) for k in "sd")
    assert d["provenance"]["dask_transfer"] == "local" and s["provenance"]["dask_transfer"] is None
    assert json.dumps(d["transfer"]["result"]) == json.dumps(s["transfer"]["result"])
    assert json.dumps(d["transfer"]["gap"]) == json.dumps(s["transfer"]["gap"])
