"""MLPs of METHOD.md §2: hidden LeakyReLU layers with a residual from the input to a middle layer.

``ResidualMLP(in_dim, out_dim, hidden, num_layers=5, skip_layer=3)``: the network input, projected
by a linear map, is added to the input of hidden layer ``skip_layer`` (1-based). The output layer is
linear. For the decoder, whose input is concat(image feature, z), the image part of the first layer
and of the skip projection is affine in the feature alone: :meth:`precompute` evaluates it once
per image and :meth:`forward_cached` reuses it for every z (the scoring hot path).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["ResidualMLP"]


class ResidualMLP(nn.Module):
    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden_dim: int = 512,
        num_layers: int = 5,
        skip_layer: int = 3,
        leaky_slope: float = 0.2,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if not 1 <= skip_layer <= num_layers:
            raise ValueError(f"skip_layer must be in [1, {num_layers}], got {skip_layer}")
        self.in_dim, self.out_dim = in_dim, out_dim
        self.skip_layer = skip_layer
        self.leaky_slope = leaky_slope
        self.dropout = dropout
        dims = [in_dim] + [hidden_dim] * num_layers
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        # projection of the network input onto the skip layer's input (layer 1 already sees the input)
        self.skip = nn.Linear(in_dim, hidden_dim) if skip_layer > 1 else None
        self.out = nn.Linear(hidden_dim, out_dim)

    def _act(self, h: torch.Tensor, dropout_mask: list[torch.Tensor] | None, i: int) -> torch.Tensor:
        h = F.leaky_relu(h, self.leaky_slope)
        if dropout_mask is not None:
            h = h * dropout_mask[i]
        elif self.dropout > 0 and self.training:
            h = F.dropout(h, self.dropout, training=True)
        return h

    def forward(self, x: torch.Tensor, dropout_mask: list[torch.Tensor] | None = None) -> torch.Tensor:
        """x: (..., in_dim) -> (..., out_dim). ``dropout_mask``: optional per-layer multiplicative masks."""
        h = x
        for i, layer in enumerate(self.layers):
            if i == self.skip_layer - 1 and self.skip is not None:
                h = h + self.skip(x)
            h = self._act(layer(h), dropout_mask, i)
        return self.out(h)

    # ---- cached evaluation for inputs split as concat(context, z) --------------------------------

    def precompute(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Image part of layer 1 and of the skip: context (B, C) -> ((B, H), (B, H) or None).

        The network input must be concat(context, z) with context first.
        """
        c = context.shape[-1]
        w0 = self.layers[0].weight[:, :c]
        a0 = F.linear(context, w0, self.layers[0].bias)
        s0 = F.linear(context, self.skip.weight[:, :c], self.skip.bias) if self.skip is not None else None
        return a0, s0

    def forward_cached(self, cache: tuple[torch.Tensor, torch.Tensor | None], z: torch.Tensor) -> torch.Tensor:
        """cache from :meth:`precompute` with leading shape (B, H); z: (B, S, Dz) -> (B, S, out_dim)."""
        a0, s0 = cache
        dz = z.shape[-1]
        h = a0[:, None, :] + F.linear(z, self.layers[0].weight[:, -dz:])
        skip = None
        if s0 is not None:
            skip = s0[:, None, :] + F.linear(z, self.skip.weight[:, -dz:])
        h = F.leaky_relu(h, self.leaky_slope)
        for i, layer in enumerate(self.layers[1:], start=1):
            if i == self.skip_layer - 1 and skip is not None:
                h = h + skip
            h = F.leaky_relu(layer(h), self.leaky_slope)
        return self.out(h)
