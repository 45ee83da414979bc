"""The benchmark end to end on a tiny configuration: any registered method runs, cells resume."""

import json

import pytest

from reloc.benchmark import executors, main, run_cell
from reloc.benchmark import run as run_module
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.registry import register_method, unregister_method
from reloc.regressor import PoseRegressor

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


class ToyRegressor(PoseRegressor):
    kind = "toy"


class ToyMethod(UncertaintyMethod):
    """A method written in a test file only: the regressor's pose; uncertainty = scale x feature norm."""

    name = "toy"
    model_class = ToyRegressor

    def __init__(self, *, scale: float = 1.0, batch_size: int = 64) -> None:
        super().__init__(batch_size=batch_size)
        self.scale = scale

    def _predict_batch(self, images, raw_features, n_samples, generator):
        feats = self._features(images, raw_features)
        return Prediction(self.model.predict_poses(features=feats), self.scale * feats.norm(dim=-1))


@pytest.fixture
def toy():
    register_method(ToyMethod)
    yield ToyMethod
    unregister_method("toy")


def test_a_newly_registered_method_runs_through_the_benchmark(toy, tiny_benchmark):
    cfg = tiny_benchmark(methods=("toy", "cvae"), method_options={"toy": {"scale": 2.0}, "cvae": {"n": 6, "m": 6}})
    out = main(cfg)
    results = json.loads((out / "results.json").read_text())
    (cell,) = results["cells"]
    toy_metrics = cell["methods"]["toy"]
    assert set(toy_metrics["axes"]) == {"lateral", "yaw", "light", "unseen"}
    assert 0.0 <= toy_metrics["overall"]["auroc_ood"] <= 1.0
    assert "mode_share" in toy_metrics  # the corridor is ambiguous: mode recovery of its point estimate
    assert results["summary"]["families"]["corridor"]["toy"]["auroc_pooled"]["values"]
    assert "| toy |" in (out / "tables.md").read_text()
    assert set(results["summary"]["axis_kinds"]["corridor"]) == {"lateral", "yaw", "light", "unseen"}


def test_cells_are_written_and_a_rerun_resumes(tiny_benchmark, monkeypatch):
    cfg = tiny_benchmark(methods=("hrapr",), seeds=(0, 1))
    out = main(cfg)
    cells = sorted(p.name for p in (out / "cells").iterdir())
    assert cells == ["corridor_s0.json", "corridor_s1.json"]
    first = json.loads((out / "results.json").read_text())

    def fail(*args, **kwargs):
        raise AssertionError("a finished cell was run again")

    monkeypatch.setattr(executors, "run_cell", fail)
    again = json.loads((main(cfg) / "results.json").read_text())
    assert again["cells"] == first["cells"]
    # another configuration does not reuse the cells
    monkeypatch.undo()
    other = tiny_benchmark(methods=("hrapr",), seeds=(0, 1), iterations=16)
    assert run_module.pending_cells(other) == [("corridor", 0), ("corridor", 1)]


def test_same_seed_same_cell(tiny_benchmark):
    cfg = tiny_benchmark(methods=("bpn", "cvae+hrapr"))
    a = run_cell(cfg, "corridor", 0)
    b = run_cell(cfg, "corridor", 0)
    assert json.dumps(a["methods"]) == json.dumps(b["methods"]) and a["frames"] == b["frames"]  # NaN-safe
    assert set(a["methods"]) == {"bpn", "cvae+hrapr"} and set(a["training"]) == {"cvae", "bpn", "hrapr"}
