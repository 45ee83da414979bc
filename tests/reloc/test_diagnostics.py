"""reloc/diagnostics.py: the collapse diagnostics say what they measure."""

import logging
import warnings

import pytest
import torch

from reloc import CVAE, get_preset
from reloc.diagnostics import LatentCollapseWarning, check_collapse, latent_diagnostics
from reloc.geometry import se3_exp


def _model_and_batch():
    torch.manual_seed(0)
    m = CVAE(get_preset("tiny").model).eval()
    g = torch.Generator().manual_seed(1)
    poses = se3_exp(0.3 * torch.randn(32, 6, generator=g))
    feats = torch.randn(32, m.feature_dim, generator=g)
    m.fit_data_stats(poses)
    return m, feats, poses


def test_diagnostics_keys_and_a_decoder_that_ignores_z():
    m, feats, poses = _model_and_batch()
    d = latent_diagnostics(m, feats, poses, generator=torch.Generator().manual_seed(0))
    assert {"kl", "kl_per_dim", "active_dims", "sigma", "z_sensitivity_m", "z_sensitivity_deg"} <= set(d)
    assert d["z_sensitivity_m"] > 0
    with torch.no_grad():  # cut z out of the decoder: its sensitivity must vanish
        m.decoder.layers[0].weight[:, -2:] = 0
        m.decoder.skip.weight[:, -2:] = 0
    d0 = latent_diagnostics(m, feats, poses, generator=torch.Generator().manual_seed(0))
    assert d0["z_sensitivity_m"] < 1e-6 and d0["z_sensitivity_deg"] < 1e-4


def test_check_collapse_warns_below_the_floor_only():
    sigma = {k: 0.1 for k in ("tx", "ty", "tz", "rx", "ry", "rz")}
    with pytest.warns(LatentCollapseWarning, match="latent collapse"):
        assert check_collapse({"kl": 0.01, "sigma": sigma, "z_sensitivity_m": 0.0, "z_sensitivity_deg": 0.0})
    assert not check_collapse({"kl": 1.0, "sigma": sigma, "z_sensitivity_m": 1.0, "z_sensitivity_deg": 1.0})


def test_check_collapse_says_it_once(caplog):
    """One message per collapse: the warning, and no log record repeating it (it printed twice)."""
    sigma = {k: 0.1 for k in ("tx", "ty", "tz", "rx", "ry", "rz")}
    diag = {"kl": 0.01, "sigma": sigma, "z_sensitivity_m": 0.0, "z_sensitivity_deg": 0.0}
    with caplog.at_level(logging.DEBUG), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert check_collapse(diag)
    said = [str(w.message) for w in caught] + [r.getMessage() for r in caplog.records]
    assert len([m for m in said if "latent collapse" in m]) == 1, said
    assert [w.category for w in caught] == [LatentCollapseWarning]
