"""``reloc evaluate`` end to end on tiny rendered datasets: labels, metrics, checkpoints, per-axis results."""

import json

import numpy as np
import pytest

from reloc.cli import main as cli
from reloc.methods import UncertaintyMethod, load_method
from reloc.registry import register_method, unregister_method
from reloc.stages.evaluate import EvaluateConfig, main

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


def _cfg(tiny_data, out, **kw):
    base = dict(
        data=(str(tiny_data["test"]), str(tiny_data["yaw"]), str(tiny_data["light"])),
        out=str(out),
        train=str(tiny_data["train"]),
        methods=("cvae", "bpn", "rvl", "hrapr", "cvae+hrapr"),
        preset="tiny",
        iterations=20,
        samples=8,
        n=8,
        m=8,
        method_options={"rvl": {"train_masks": 2}},
        pooled=True,
        figures=False,
        progress=False,
        device="cpu",
    )
    base.update(kw)
    return EvaluateConfig(**base)


def test_trains_predicts_reports_per_axis_then_reloads(tiny_data, tmp_path):
    out = main(_cfg(tiny_data, tmp_path / "out"))
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["methods"]) == {"cvae", "bpn", "rvl", "hrapr", "cvae+hrapr"}
    for name, block in metrics["methods"].items():
        assert set(block["scenes"]) == {"test", "yaw", "light", "pooled"}
        # light at scale 1.0 is the unchanged lighting: in distribution (the old rule counted it as OOD)
        assert block["scenes"]["light"]["n"] == 12 and block["scenes"]["light"]["n_ood"] == 6
        assert block["scenes"]["yaw"]["n_ood"] == 6  # yaw level 0 is in distribution too
        pooled = block["scenes"]["pooled"]
        assert pooled["n"] == 36 and pooled["n_ood"] == 12 and 0.0 <= pooled["auroc_ood"] <= 1.0
        assert "auroc_ood" not in block["scenes"]["test"]  # one kind only: undefined
        assert set(pooled["axes"]) == {"yaw", "light"}  # per-axis metrics where test and OOD frames meet
        for axis in pooled["axes"].values():
            assert {"spearman_translation", "spearman_distance", "auroc_ood", "auroc_ood_far"} <= set(axis)
        rule = block["scenes"]["test"]["error_rule"]
        assert rule == ("point" if name == "hrapr" else "closest_10%_of_8_samples")
        saved = np.load(out / "predictions" / name.replace("+", "_") / "light.npz")
        assert saved["point"].shape == (12, 4, 4) and saved["in_distribution"].sum() == 6
    for name in ("cvae", "bpn", "rvl", "hrapr"):
        assert (out / "checkpoints" / f"{name}.pt").is_file()
    assert load_method(out / "checkpoints" / "rvl.pt").train_masks == 2
    timings = json.loads((out / "timings.json").read_text())
    assert all(t["predict_ms_per_image"]["test"] > 0 and t["train_seconds"] > 0 for t in timings.values())

    # second run: the checkpoints are loaded, no training set needed, the same numbers
    again = main(_cfg(tiny_data, tmp_path / "out2", train=None, checkpoints=str(out / "checkpoints")))
    assert json.loads((again / "metrics.json").read_text()) == metrics
    assert all(t["train_seconds"] is None for t in json.loads((again / "timings.json").read_text()).values())


def test_command_line_with_method_options(tiny_data, tmp_path, capsys):
    argv = [
        "evaluate",
        "--data",
        str(tiny_data["test"]),
        "--methods",
        "hrapr",
        "bpn",
        "--train",
        str(tiny_data["train"]),
        "--preset",
        "tiny",
        "--iterations",
        "10",
        "--samples",
        "4",
        "--option",
        "hrapr.radius=0.5",
        "bpn.passes=6",
        "--out",
        str(tmp_path / "cli"),
        "--no-figures",
        "--no-progress",
        "--device",
        "cpu",
    ]
    assert cli(argv) == 0
    assert "hrapr" in capsys.readouterr().out
    assert load_method(tmp_path / "cli" / "checkpoints" / "hrapr.pt").radius == 0.5
    assert load_method(tmp_path / "cli" / "checkpoints" / "bpn.pt").passes == 6


def test_config_errors_before_any_work(tiny_data, tmp_path):
    with pytest.raises(ValueError, match=r"unknown uncertainty method 'posenet'; known methods: cvae"):
        _cfg(tiny_data, tmp_path / "o", methods=("posenet",))
    with pytest.raises(ValueError, match="--train TRAIN_DIR"):
        _cfg(tiny_data, tmp_path / "o", train=None)
    with pytest.raises(ValueError, match="unknown option passes for method 'hrapr'"):
        _cfg(tiny_data, tmp_path / "o", method_options={"hrapr": {"passes": 3}})
    with pytest.raises(FileNotFoundError, match="no such dataset folder"):
        _cfg(tiny_data, tmp_path / "o", data=(str(tmp_path / "missing"),))
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        _cfg(tiny_data, tmp_path / "afile" / "out")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        main(_cfg(tiny_data, tmp_path / "o", train=None, checkpoints=str(tmp_path / "none"), methods=("bpn",)))


class _TakesN(UncertaintyMethod):
    name = "takes-n"
    sample_count_options = ("n",)

    def __init__(self, *, n: int = 10, batch_size: int = 64) -> None:
        super().__init__(batch_size=batch_size)
        self.n = n


def test_n_and_m_reach_every_method_that_takes_them(tmp_path):
    def cfg(**kw):
        return EvaluateConfig(data=(str(tmp_path),), checkpoints=str(tmp_path / "ck"), out=str(tmp_path / "o"), **kw)

    c = cfg(n=5, m=3, method_options={"cvae-ensemble": {"m": 7}})
    assert c.options_for("cvae") == {"n": 5, "m": 3} and c.options_for("bpn") == {}
    assert c.options_for("cvae-ensemble") == {"n": 5, "m": 7}  # --n reaches the ensemble; --option wins
    assert c.methods == ("cvae", "bpn", "rvl", "hrapr")  # model methods, not the costly ensemble
    register_method(_TakesN)
    try:
        c = cfg(n=5, m=3)
        assert c.methods[-1] == "takes-n" and c.options_for("takes-n") == {"n": 5}
    finally:
        unregister_method("takes-n")
