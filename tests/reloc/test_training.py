"""reloc/training.py: the one trainer (hooks, seeds, feature cache, errors) and data-parallel training."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from reloc.methods import make_method
from reloc.methods.rvl import RVLRegressor
from reloc.model import CVAE
from reloc.regressor import PoseRegressor
from reloc.training import FiniteLossCheck, TrainResult, train_model

pytestmark = [
    pytest.mark.usefixtures("one_thread"),
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
]

ROOT = Path(__file__).resolve().parents[2]


def test_same_seed_same_run_and_the_history_is_logged(scenes):
    mcfg, tcfg = scenes.tiny(iterations=30, seed=4)
    feats, poses = scenes.latent(40, seed=0)
    runs = []
    for _ in range(2):
        torch.manual_seed(0)
        model = CVAE(mcfg)
        runs.append(
            (model, train_model(model, poses, raw_features=feats, cfg=tcfg.replace(log_every=10), progress=False))
        )
    (a, ra), (b, rb) = runs
    assert [h["iteration"] for h in ra.history] == [10, 20, 30] and ra.final == ra.history[-1]
    assert json.dumps(ra.history) == json.dumps(rb.history)
    assert all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())
    assert {"loss", "recon", "kl_batch", "kl", "z_sensitivity_m", "beta", "lr"} <= set(ra.final)
    assert isinstance(ra, TrainResult) and ra.ms_per_iter > 0 and not a.training  # left in eval mode


def test_the_loss_goes_down_for_every_kind_of_model(scenes):
    mcfg, tcfg = scenes.tiny(iterations=120, seed=1)
    images, poses = scenes.images(48, seed=3)
    for model in (CVAE(mcfg), PoseRegressor(mcfg), RVLRegressor(mcfg, train_masks=2)):
        result = train_model(model, poses, images=images, cfg=tcfg.replace(log_every=20), progress=False)
        losses = [h["loss"] for h in result.history]
        assert losses[-1] < losses[0], (model.kind, losses)


def test_augmented_training_is_seeded(scenes):
    """Features on the fly with the docs/method.md §6 augmentation (the paper presets' path): same seed, same run."""
    mcfg, tcfg = scenes.tiny(iterations=4, seed=5)
    images, poses = scenes.images(16, seed=3)
    cfg = tcfg.replace(augment=True, cache_features=False, log_every=2, batch_size=8)
    runs = []
    for seed in (5, 5, 6):
        torch.manual_seed(0)
        model = CVAE(mcfg.replace(resize_shorter=36))
        runs.append(train_model(model, poses, images=images, cfg=cfg.replace(seed=seed), progress=False).history)
    assert json.dumps(runs[0]) == json.dumps(runs[1]) and json.dumps(runs[0]) != json.dumps(runs[2])


def test_bad_inputs(scenes):
    mcfg, tcfg = scenes.tiny(iterations=2)
    feats, poses = scenes.latent(8, seed=0)
    with pytest.raises(ValueError, match="pass images or raw_features"):
        train_model(CVAE(mcfg), poses, cfg=tcfg)
    with pytest.raises(ValueError, match="RVL drops input pixels|trains on images"):
        train_model(RVLRegressor(mcfg), poses, raw_features=feats, cfg=tcfg)
    with pytest.raises(ValueError, match="need at least 2 poses"):
        train_model(CVAE(mcfg), poses[:1], raw_features=feats[:1], cfg=tcfg)
    with pytest.raises(ValueError, match="cached features need a frozen backbone"):
        train_model(CVAE(mcfg.replace(freeze_backbone=False)), poses, raw_features=feats, cfg=tcfg)


def test_a_non_finite_loss_is_named_before_its_step_on_a_cpu(scenes):
    mcfg, tcfg = scenes.tiny(iterations=20, seed=2)
    feats, poses = scenes.latent(16, seed=0)
    model = CVAE(mcfg)
    real_loss = model.training_loss

    def loss_nan_at_7(features, world_from_cam, generator, iteration, cfg):
        loss, terms = real_loss(features, world_from_cam, generator, iteration, cfg)
        return (loss * float("nan") if iteration == 7 else loss), terms

    model.training_loss = loss_nan_at_7
    with pytest.raises(RuntimeError, match=r"non-finite loss at iteration 7 \(nan\); lower the learning rate"):
        train_model(model, poses, raw_features=feats, cfg=tcfg.replace(log_every=5), progress=False)
    assert all(bool(torch.isfinite(p).all()) for p in model.parameters())  # the bad step did not run


@pytest.mark.parametrize("every", [1, 4, 100])
def test_the_finite_loss_check_names_the_first_bad_iteration_at_its_cadence(every):
    check = FiniteLossCheck(every)
    losses = [1.0, 2.0, float("inf"), float("nan"), 3.0, 4.0]
    raised_at = None
    for it, v in enumerate(losses):
        try:
            check.update(torch.tensor(v), it)
        except RuntimeError as e:
            raised_at = it
            assert "non-finite loss at iteration 2 (inf)" in str(e)
            break
    assert raised_at == (2 if every == 1 else 3 if every == 4 else None)
    if raised_at is None:  # not yet read: an explicit check (the trainer's at a log point) raises
        with pytest.raises(RuntimeError, match=r"iteration 2 \(inf\)"):
            check.check()
    with pytest.raises(ValueError, match="every must be >= 1"):
        FiniteLossCheck(0)


def test_under_distributed_every_process_raises_at_the_earliest_bad_iteration(monkeypatch):
    """Two processes, simulated: this one saw a bad loss at iteration 3, the other at 1 (all_reduce MIN)."""
    monkeypatch.setattr(torch.distributed, "is_initialized", lambda: True)
    other = {"first": 1}

    def all_reduce(t, op):
        assert op == torch.distributed.ReduceOp.MIN
        t.copy_(torch.minimum(t, torch.tensor(other["first"])))

    monkeypatch.setattr(torch.distributed, "all_reduce", all_reduce)
    check = FiniteLossCheck(100)
    for it, v in enumerate([1.0, 2.0, 3.0, float("nan")]):
        check.update(torch.tensor(v), it)
    with pytest.raises(RuntimeError, match=r"non-finite loss at iteration 1 \(on another process\)"):
        check.check()
    other["first"] = 2**63 - 1  # the other process saw none ("never")
    with pytest.raises(RuntimeError, match=r"non-finite loss at iteration 3 \(nan\)"):
        check.check()
    quiet = FiniteLossCheck(100)
    quiet.update(torch.tensor(1.0), 0)
    quiet.check()  # nobody saw one


def test_the_finite_loss_check_is_quiet_on_finite_losses():
    check = FiniteLossCheck(2)
    for it in range(6):
        check.update(torch.tensor(float(it)), it, check=True)
    check.check()


def _torchrun(args: list[str], nproc: int, cwd: Path) -> subprocess.CompletedProcess:
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent)) or "torchrun"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "CVAE_RELOC_THREADS": "1"}
    cmd = [torchrun, "--standalone", f"--nproc_per_node={nproc}", "-m", "reloc.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def ddp_data(tmp_path_factory):
    from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset

    try:
        return generate_dataset(
            GenerateConfig(
                family="corridor",
                split="train",
                frames=64,
                size=32,
                seed=0,
                out=tmp_path_factory.mktemp("ddp") / "train",
                progress=False,
            )
        )
    except RenderingUnavailable as e:  # pragma: no cover
        pytest.skip(str(e))


def _train_args(data: Path, out: Path, method: str, iterations: int) -> list[str]:
    return [
        "train",
        "--data",
        str(data),
        "--method",
        method,
        "--preset",
        "tiny",
        "--iterations",
        str(iterations),
        "--train",
        "log_every=1",
        "batch_size=32",
        "--out",
        str(out),
        "--no-progress",
        "--device",
        "cpu",
    ]


@pytest.mark.parametrize("method", ["hrapr"])
def test_torchrun_two_processes_match_one_with_the_same_global_batch(ddp_data, tmp_path, method):
    """HR-APR's regressor has no random draws in its loss: two gloo processes, each with half of every
    global batch and averaged gradients, must give the single-process loss curve up to float summation
    order; the checkpoint is written once (rank 0) and loads."""
    single = tmp_path / "single.pt"
    r = subprocess.run(
        [sys.executable, "-m", "reloc.cli", *_train_args(ddp_data, single, method, 25)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "CVAE_RELOC_THREADS": "1"},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    ddp = tmp_path / "ddp.pt"
    r = _torchrun(_train_args(ddp_data, ddp, method, 25), 2, ROOT)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    a = [h["loss"] for h in json.loads(single.with_suffix(".history.json").read_text())["history"]]
    b = [h["loss"] for h in json.loads(ddp.with_suffix(".history.json").read_text())["history"]]
    assert len(a) == len(b) == 25
    np.testing.assert_allclose(b, a, rtol=2e-4, atol=2e-4)
    from reloc.methods import load_method

    loaded = load_method(ddp)
    assert loaded.name == method and sorted(p.name for p in tmp_path.iterdir()) == [
        "ddp.history.json",
        "ddp.pt",
        "single.history.json",
        "single.pt",
    ]
    meta = torch.load(ddp, weights_only=True)["meta"]
    assert meta["distributed"] == {"processes": 2, "backend": "gloo"}


@pytest.mark.integration
def test_torchrun_cvae_loss_curve_matches_within_monte_carlo_noise(ddp_data, tmp_path):
    """The CVAE's loss has MC draws (each process its own stream): the curves agree within a tolerance."""
    single, ddp = tmp_path / "s.pt", tmp_path / "d.pt"
    r = subprocess.run(
        [sys.executable, "-m", "reloc.cli", *_train_args(ddp_data, single, "cvae", 60)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "CVAE_RELOC_THREADS": "1"},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    r = _torchrun(_train_args(ddp_data, ddp, "cvae", 60), 2, ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    a = np.array([h["loss"] for h in json.loads(single.with_suffix(".history.json").read_text())["history"]])
    b = np.array([h["loss"] for h in json.loads(ddp.with_suffix(".history.json").read_text())["history"]])
    smooth = lambda x: np.convolve(x, np.ones(10) / 10, mode="valid")  # noqa: E731
    assert np.abs(smooth(a) - smooth(b)).max() < 0.1 * (a.max() - a.min()) + 0.1
    assert make_method("cvae") is not None
