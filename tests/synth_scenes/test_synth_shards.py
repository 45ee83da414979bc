"""synth_scenes/shards.py: frame ranges, local worker processes and Ray, killed workers retried."""

import importlib.util
import logging

import pytest

from synth_scenes import GenerateConfig, generate_dataset, load_dataset
from synth_scenes.shards import FAULT_ENV, ExecutorUnavailable, ShardFailed, check_executor, shard_ranges


@pytest.mark.parametrize("n, k", [(1, 1), (5, 1), (5, 5), (5, 9), (22, 3), (100, 7)])
def test_shard_ranges_cover_every_frame_once(n, k):
    ranges = shard_ranges(n, k)
    assert len(ranges) == min(n, k)
    assert ranges[0][0] == 0 and ranges[-1][1] == n
    assert all(a < b for a, b in ranges) and all(b == c for (_, b), (c, _) in zip(ranges, ranges[1:]))
    sizes = [b - a for a, b in ranges]
    assert max(sizes) - min(sizes) <= 1
    with pytest.raises(ValueError):
        shard_ranges(0, 1)


def test_executor_check():
    with pytest.raises(ValueError, match="executor must be one of"):
        check_executor("dask")
    if importlib.util.find_spec("ray") is None:
        with pytest.raises(ExecutorUnavailable, match="pip install"):
            check_executor("ray")


def cfg(out, **kw):
    base = dict(family="corridor", split="ood", ood="yaw", frames=4, size=16, seed=3, progress=False)
    return GenerateConfig(**{**base, **kw, "out": out})


@pytest.fixture(scope="module")
def reference(gl_ok, tmp_path_factory):
    return generate_dataset(cfg(tmp_path_factory.mktemp("ref") / "ds"))


def test_killed_local_worker_is_retried_and_reported(reference, tmp_path, monkeypatch, caplog, tree_bytes):
    monkeypatch.setenv(FAULT_ENV, "kill-shard:6")  # shards of 20 frames in 3: [0, 6), [6, 13), [13, 20)
    with caplog.at_level(logging.WARNING, logger="synth_scenes"):
        out = generate_dataset(cfg(tmp_path / "ds", workers=2, shards=3))
    assert "shard [6, 13) failed (worker process" in caplog.text and "killed by SIGKILL" in caplog.text
    assert "retrying (attempt 2)" in caplog.text and "1 shard failure(s), all retried" in caplog.text
    assert tree_bytes(out) == tree_bytes(reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_exhausted_retries_raise_and_the_rest_resumes(reference, tmp_path, monkeypatch, tree_bytes):
    monkeypatch.setenv(FAULT_ENV, "kill-shard:6")
    with pytest.raises(
        ShardFailed, match=r"shard \[6, 13\) failed 1 times; last: worker process \d+ killed by SIGKILL"
    ):
        generate_dataset(cfg(tmp_path / "ds", workers=2, shards=3, retries=0))
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "ds")
    monkeypatch.delenv(FAULT_ENV)
    out = generate_dataset(cfg(tmp_path / "ds", workers=2, shards=3))
    assert tree_bytes(out) == tree_bytes(reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_ray_executor_is_byte_identical_and_retries_a_killed_worker(
    reference, tmp_path, monkeypatch, caplog, tree_bytes
):
    ray = pytest.importorskip("ray", reason="executor 'ray' needs `pip install ray`")
    if ray.is_initialized():
        pytest.skip("a Ray instance is already running in this process")
    monkeypatch.setenv(FAULT_ENV, "kill-shard:13")  # inherited by the local Ray started for the run
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    with caplog.at_level(logging.WARNING, logger="synth_scenes"):
        out = generate_dataset(cfg(tmp_path / "ds", executor="ray", workers=2, shards=3))
    assert "shard [13, 20) failed" in caplog.text and "retrying (attempt 2)" in caplog.text
    assert tree_bytes(out) == tree_bytes(reference)
    assert not ray.is_initialized()  # the instance started for the run was shut down
