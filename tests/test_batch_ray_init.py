"""A Ray batch runs only on a Ray cluster the caller started: without ``ray.init`` it is refused (a local
cluster that Ray would start listens on the machine's network address), and no cluster is started."""

import pytest

ray = pytest.importorskip("ray")

import particledyn as pd  # noqa: E402


def test_a_ray_batch_without_ray_init_is_refused_and_starts_no_cluster():
    if ray.is_initialized():
        pytest.skip("Ray was started by another test in this process")
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0]], None, 1.0)
    with pytest.raises(pd.SceneError, match=r"ray\.init"):
        pd.Batch(b, 2, devices=["cpu", "cpu"], engine="ray")
    assert not ray.is_initialized()
