"""reloc/posemodel.py: the shared feature pipeline, parametrisation, partial fine-tuning and shared backbones."""

import numpy as np
import pytest
import torch

from reloc import CVAE, ModelConfig, get_preset
from reloc.geometry import se3_exp
from reloc.posemodel import check_images, prepare_images, resize_shorter_edge, resized_size
from reloc.regressor import PoseRegressor


def test_prepare_images_resizes_the_shorter_edge_and_centre_crops():
    img = np.zeros((2, 40, 80, 3), np.uint8)
    img[:, :, 38:42] = 255  # a bright vertical band in the middle
    x = prepare_images(img, 16, 20, torch.device("cpu"))
    assert x.shape == (2, 3, 16, 16) and float(x[0, :, :, 7:9].mean()) > float(x[0, :, :, :2].mean())
    with pytest.raises(ValueError, match="NaN or inf"):
        prepare_images(torch.full((1, 3, 8, 8), float("nan")), 8, 8, torch.device("cpu"))
    with pytest.raises(TypeError, match="uint8 or floating point"):
        prepare_images(torch.zeros((1, 8, 8, 3), dtype=torch.int32), 8, 8, torch.device("cpu"))
    assert check_images(img) == 2
    with pytest.raises(ValueError, match="got 0 images"):
        check_images(img[:0])


def test_pose_parametrisation_round_trips_and_both_models_share_it():
    poses = se3_exp(0.5 * torch.randn(16, 6, generator=torch.Generator().manual_seed(0)))
    for cls in (CVAE, PoseRegressor):
        m = cls(get_preset("tiny").model)
        m.fit_data_stats(poses)
        v = m.pose_to_input(poses)
        assert v.shape == (16, 9)
        back = m.output_to_pose(v)
        torch.testing.assert_close(back, poses.float(), atol=1e-5, rtol=1e-5)


def test_partial_fine_tuning_freezes_all_but_the_last_stages():
    cfg = ModelConfig(
        backbone="small_cnn",
        image_size=32,
        resize_shorter=32,
        trainable_backbone_stages=1,
        hidden_dim=16,
        num_layers=2,
        skip_layer=1,
    )
    m = CVAE(cfg)
    stages = m.backbone.stages()
    assert all(not p.requires_grad for s in stages[:-1] for p in s.parameters())
    assert all(p.requires_grad for p in stages[-1].parameters())
    m.train()
    frozen_bn = [mod for mod in stages[0].modules() if isinstance(mod, torch.nn.BatchNorm2d)]
    tuned_bn = [mod for mod in stages[-1].modules() if isinstance(mod, torch.nn.BatchNorm2d)]
    assert frozen_bn and not any(mod.training for mod in frozen_bn)  # frozen stages keep their statistics
    assert tuned_bn and all(mod.training for mod in tuned_bn)
    with pytest.raises(ValueError, match="needs freeze_backbone=False"):
        ModelConfig(freeze_backbone=True, trainable_backbone_stages=1)
    with pytest.raises(ValueError, match="has 4 stages"):
        CVAE(cfg.replace(trainable_backbone_stages=5))


def test_a_frozen_backbone_can_be_shared_and_only_a_frozen_one():
    cfg = get_preset("tiny").model
    a = CVAE(cfg)
    b = CVAE(cfg, backbone=a.backbone)
    assert b.backbone is a.backbone
    with pytest.raises(ValueError, match="only a frozen backbone can be shared"):
        CVAE(cfg.replace(freeze_backbone=False), backbone=a.backbone)


@pytest.mark.parametrize(
    "hw,shorter,want",
    [
        ((256, 341), 256, (256, 341)),
        ((480, 640), 256, (256, 341)),
        ((640, 480), 244, (325, 244)),
        ((37, 37), 32, (32, 32)),
    ],
)
def test_resized_size_scales_the_shorter_edge_and_keeps_the_aspect(hw, shorter, want):
    """The one rule for the training augmentation, the test-time pipeline and fit_square's intrinsics."""
    assert resized_size(*hw, shorter) == want
    x = torch.rand(1, 3, *hw)
    assert tuple(resize_shorter_edge(x, shorter).shape[-2:]) == want
    assert resize_shorter_edge(x, hw[0] if hw[0] <= hw[1] else hw[1]) is x  # already fits: unchanged
