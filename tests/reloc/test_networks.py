"""ResidualMLP: the cached (per-image first layer) evaluation, and its blocked no-grad path."""

import pytest
import torch

import reloc.networks as networks
from reloc.networks import ResidualMLP


@pytest.mark.parametrize("skip_layer", [1, 3, 5])
@pytest.mark.parametrize(("B", "S"), [(1, 7), (3, 1000), (5, 33)])
def test_blocked_no_grad_path_equals_the_autograd_path_bit_for_bit(skip_layer, B, S, monkeypatch):
    torch.manual_seed(0)
    net = ResidualMLP(20 + 2, 9, hidden_dim=64, num_layers=5, skip_layer=skip_layer)
    context, z = torch.randn(B, 20), torch.randn(B, S, 2)
    plain = net(torch.cat([context[:, None].expand(B, S, 20), z], -1))
    with torch.no_grad():
        cache = net.precompute(context)
        reference = net._forward_cached_autograd(*cache, z)
        for block_bytes in (64 * 4 * 128, 64 * 4 * 300, 2**20):  # blocks of 128 and 300 rows, one block
            monkeypatch.setattr(networks, "ROW_BLOCK_BYTES", block_bytes)
            blocked = net.forward_cached(cache, z)
            assert torch.equal(blocked, reference), block_bytes
    torch.testing.assert_close(reference, plain.detach(), atol=1e-5, rtol=1e-5)


def test_gradients_use_the_autograd_path():
    net = ResidualMLP(6, 3, hidden_dim=16)
    context, z = torch.randn(2, 4), torch.randn(2, 5, 2, requires_grad=True)
    out = net.forward_cached(net.precompute(context), z)
    out.sum().backward()
    assert z.grad is not None and net.layers[1].weight.grad is not None


def test_forward_cached_checks_shapes():
    net = ResidualMLP(6, 3, hidden_dim=16)
    with pytest.raises(ValueError, match=r"z must have shape \(B, S, Dz\) with B = 2"):
        net.forward_cached(net.precompute(torch.randn(2, 4)), torch.randn(3, 5, 2))
