"""Features extractor for the adapter's Dict obs: a small CNN on the crops + an MLP on the state.

Why our own: SB3's NatureCNN needs >= 36 px inputs (8x8 stride-4 first layer) and SB3 would
otherwise flatten a float image into an MLP. The crops are 32 x 32 px (6.4 m at 0.2 m/px) with
4 (past) to 10 (past + forecast) channels. Two stride-2 3x3 convolutions first (the maps are
smooth Gaussians of sigma = 3 px, so full-resolution features buy nothing), then one at 8 x 8,
see about 3 m around each output cell; about 1.5 M multiply-adds per sample, 5x fewer than a
full-resolution first layer, which on this CPU made PPO's update the bottleneck (measured). The channel count
is the only difference between the ``past`` and ``forecast`` networks, so their training-speed
difference is the forecasting overhead and little else.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class CrowdCNN(BaseFeaturesExtractor):
    """``{"maps": (C, S, S), "robot": (7,)}`` -> features ``(cnn_dim + state_dim,)``.

    A ``"state"``-only obs (no ``"maps"``) gives just the state MLP, so the blind baseline uses
    the same head.
    """

    def __init__(self, observation_space: gym.spaces.Dict, cnn_dim: int = 128, state_dim: int = 64,
                 channels: tuple[int, int, int] = (16, 32, 32)):
        has_maps = "maps" in observation_space.spaces
        super().__init__(observation_space, features_dim=(cnn_dim if has_maps else 0) + state_dim)
        self.cnn: nn.Module | None = None
        if has_maps:
            c, h, w = observation_space["maps"].shape
            c1, c2, c3 = channels
            conv = nn.Sequential(
                nn.Conv2d(c, c1, 3, stride=2, padding=1), nn.ReLU(),
                nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.ReLU(),
                nn.Conv2d(c2, c3, 3, stride=1, padding=1), nn.ReLU(),
                nn.Flatten(),
            )
            with torch.no_grad():
                n_flat = conv(torch.zeros(1, c, h, w)).shape[1]
            self.cnn = nn.Sequential(conv, nn.Linear(n_flat, cnn_dim), nn.ReLU())
        n_state = observation_space["robot"].shape[0]
        self.state = nn.Sequential(nn.Linear(n_state, state_dim), nn.ReLU())

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        s = self.state(obs["robot"])
        if self.cnn is None:
            return s
        return torch.cat([self.cnn(obs["maps"]), s], dim=1)
