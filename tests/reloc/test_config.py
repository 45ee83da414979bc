"""reloc/config.py: validated configs, presets, and the one key=value override parser."""

import math

import pytest

from reloc.config import PRESETS, ModelConfig, TrainConfig, get_preset, parse_key_values, replace_checked


def test_presets_are_valid_and_named():
    assert {"paper", "cpu", "tiny"} <= set(PRESETS)
    for name, preset in PRESETS.items():
        assert isinstance(preset.model, ModelConfig) and isinstance(preset.train, TrainConfig), name
        assert preset.description
    with pytest.raises(ValueError, match="unknown preset 'huge'; choose one of"):
        get_preset("huge")


def test_paper_cpu_presets_train_on_the_papers_schedule():
    """'paper-cpu' is the paper's training (every TrainConfig field of 'paper') on cached frozen features;
    'paper-cpu-mc8' differs from it only in the Monte Carlo sample count."""
    paper, ours, mc8 = (get_preset(n) for n in ("paper", "paper-cpu", "paper-cpu-mc8"))
    differ = {k for k, v in paper.train.to_dict().items() if ours.train.to_dict()[k] != v}
    assert differ == {"augment", "cache_features"}  # cached features cannot be augmented
    assert ours.model.freeze_backbone and ours.train.cache_features and not ours.train.augment
    assert ours.model.hidden_dim == paper.model.hidden_dim and ours.model.num_layers == paper.model.num_layers
    assert (paper.train.iterations, paper.train.batch_size, paper.train.mc_samples) == (30_000, 128, 100)
    assert mc8.train == ours.train.replace(mc_samples=8) and mc8.model == ours.model


def test_round_trips():
    m = get_preset("cpu").model
    assert ModelConfig.from_dict(m.to_dict()) == m
    t = get_preset("cpu").train
    assert TrainConfig.from_dict(t.to_dict()) == t
    with pytest.raises(ValueError, match="unknown TrainConfig fields"):
        TrainConfig.from_dict({**t.to_dict(), "free_bit": 2})


def test_parse_key_values():
    assert parse_key_values(["latent_dim=4", "lr=1e-3", "name=x", "flag=true", "r=[1, 2]", "e="]) == {
        "latent_dim": 4,
        "lr": 1e-3,
        "name": "x",
        "flag": True,
        "r": [1, 2],
        "e": "",
    }
    for bad in ("noequals", "=3"):
        with pytest.raises(ValueError, match=f"--model: expected KEY=VALUE, got '{bad}'"):
            parse_key_values([bad], "--model")


@pytest.mark.parametrize(
    "config, overrides, pattern",
    [
        (TrainConfig(), {"free_bit": 2}, r"--train: unknown key free_bit; valid keys: iterations, batch_size"),
        (TrainConfig(), {"bogus": 1, "bogus2": 1}, r"--train: unknown keys bogus, bogus2; valid keys:"),
        (ModelConfig(), {"image_size": "abc"}, r"--model image_size='abc': expected an integer"),
        (ModelConfig(), {"freeze_backbone": 1}, r"expected true or false"),
        (TrainConfig(), {"free_bits": "nan"}, r"--train: free_bits must be a finite number >= 0"),
        (TrainConfig(), {"batch_size": 0}, r"batch_size must be an integer in \[1, 1000000\], got 0"),
        (TrainConfig(), {"batch_size": -3}, r"batch_size must be an integer in \[1, 1000000\], got -3"),
        (TrainConfig(), {"lr": -1}, r"lr must be a finite number > 0"),
        (ModelConfig(), {"logvar_range": [1]}, r"expected a list of 2 values"),
        (ModelConfig(), {"backbone": "vgg"}, r"unknown backbone 'vgg'"),
    ],
)
def test_bad_overrides_give_one_line_errors(config, overrides, pattern):
    what = "--train" if isinstance(config, TrainConfig) else "--model"
    with pytest.raises(ValueError, match=pattern) as info:
        replace_checked(config, overrides, what)
    assert "\n" not in str(info.value)


def test_good_overrides_are_coerced():
    t = replace_checked(TrainConfig(), {"iterations": 5.0, "lr": 1, "grad_clip": None}, "--train")
    assert t.iterations == 5 and isinstance(t.iterations, int) and t.lr == 1.0 and t.grad_clip is None
    m = replace_checked(ModelConfig(), {"logvar_range": [-3, 2], "encoder_hidden_dim": None}, "--model")
    assert m.logvar_range == (-3.0, 2.0)


def test_nan_and_inf_are_refused_where_they_make_no_sense():
    for field in ("free_bits", "lr", "weight_decay", "grad_clip"):
        with pytest.raises(ValueError, match=field):
            TrainConfig(**{field: math.nan})
    with pytest.raises(ValueError, match="noise_init_sigma"):
        ModelConfig(noise_init_sigma=math.inf)
    assert TrainConfig().kl_weight(0) == 0.0 and TrainConfig().kl_weight(30_000) == 1.0
