"""The CrowdMAC configuration: architecture and loss settings, saved as JSON in every checkpoint.

Named configs live in ``CONFIGS``: ``paper`` is the published model, the others are what a 2-core CPU
budget trains (``small_local`` is shipped). The model itself is in ``crowdmac/model.py``.

Switchable deviations (all off in the ``paper`` config; documented because the metric needs them):
* ``out_act`` applied to the head's output during training: "none" (paper) | "softplus" | "relu" |
  "relu_st" (ReLU forward, identity backward). Why "relu_st" (the shipped weights): with a plain
  ReLU on top of the residual, an empty pixel whose pre-activation is negative gets no gradient,
  so the model can learn to remove density but not to put it where a person will walk. Measured
  on the sim validation clips (true mass 16.6 people per frame): ReLU runs' forecasts fell to
  12 -> 6 people from the first to the last future frame and their val AD_JS rose from 0.21 to
  0.31-0.33 within 10k samples, with or without the L1 term; with "none" val improved steadily
  (0.209 -> 0.2035 over 30k samples) but the inference clamp turned its negative ripples into a
  positive haze (19-24 people). The straight-through ReLU keeps the forward pass non-negative,
  so haze is penalised, while every pixel still receives the gradient of its error.
* ``residual``: predict on top of copy-last. Each masked token (t, r, c) gets as baseline the (r, c)
  patch of the nearest *visible* observation at that place, repeated over its 4 frames, x 100: the
  last frame of the latest visible token (t' < t, r, c), else the first frame of the earliest visible
  token (t' > t, r, c), else zero. At inference (all past visible) this is exactly copy-last for every
  future token. Why this rule: it never leaks a masked frame, and it gives every masked token a
  baseline under every task (past prediction, interpolation, TDM that hides the last observed
  frame), so the head always learns a correction (an earlier rule gave copy-last only when the
  token holding frame ``t_obs - 1`` was visible, and zero otherwise, so the head had to emit
  deltas for some tokens and absolute maps for others). Why a residual at all: a from-scratch MAE
  must first learn to move density from input to output positions, which a 2-core CPU budget
  does not afford (DESIGN §10: 0.552 AD_JS on zara1 after 13 minutes vs copy-last 0.426); with
  the baseline it starts at copy-last.
* ``l1_weight``: adds ``l1_weight * mean|pred - target|`` (same x100 units) to the masked-token
  MSE. Off in the shipped weights: L1's optimum is the median, which is zero wherever a person's
  future position is uncertain, so forecasts lose mass over the horizon (see ``out_act``).
* ``input_scale``, ``pos_embed="3d"``, ``attn_bias="local"`` (all three in ``small_local``, the
  shipped CPU config): the paper's encoder input is the raw map (a person peaks at 0.018), so at
  init a token's content is ~1% of its position embedding, and attention is content-free and
  nearly uniform over 500 tokens. Measured: the forecast of the initialised model barely depended
  on its input; ``small_res`` trained on ``crossing`` clips only, with clean inputs and future-only
  masking, sat at copy-last's MSE (0.421) for 10k samples, and could not fit even 16 clips in 300
  steps. With all three the same run fell to 0.33 by 5.5k samples and val AD_JS from 0.290 to
  0.248. Input x100 alone stayed at copy-last for 6k samples; the bias (with or without input
  x100) was only tried in a 100-step fit of 16 clips, too short to tell. Which of the three is
  needed was not isolated.
* ``future_decay``: weights the masked-token MSE of future time index k (0, 1, 2: frames 1-4,
  5-8, 9-12 ahead) by ``future_decay**k``. Why: the errors of the far future, which no model can
  remove, dominate the uniform loss, so its gradient teaches blur and the first future frames stay
  at copy-last (measured on ``crossing``: 0.4 s-ahead MSE 0.086 against copy-last's 0.085 after
  the first ``sim`` stage). With future-only masking and decay 0.1 it fell to 0.063 in 45k
  samples (held-out sim AD_JS 0.185 -> 0.157); with TDM kept, decay alone did not move it
  (crowdmac/schedule.py). A robot planner needs the first seconds most.
* ``visible_weight``: also decodes the visible tokens (on top of their own content when
  ``residual``) and adds ``visible_weight`` x their MSE against the *clean* maps. Why: a missed
  person is absent from the input token but present in the target, so the model learns to impute
  them, and ``complete()`` reads the result in one pass. Masking a token to predict it instead
  throws away its own frames, the best evidence; that made completed maps worse than the observed
  ones (JS 0.116 against 0.082 at 30% misses; 0.051 with this loss).
* Inference always clamps predictions at 0: the JS metric normalises without clamping, so negative
  density is never useful (DESIGN §10). ``Forecaster(mass="last")`` additionally rescales each
  forecast frame to the last observed frame's total mass (off by default).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields


OUT_ACTS = ("none", "softplus", "relu", "relu_st")
POS_EMBEDS = ("1d", "3d")
ATTN_BIASES = ("none", "local")


@dataclass
class CrowdMACConfig:
    """Architecture + loss settings; saved (as JSON) inside every checkpoint and weights file."""

    frames: int = 20
    t_obs: int = 8
    img: int = 80
    tubelet: int = 4
    patch: int = 8
    enc_dim: int = 384
    enc_depth: int = 12
    enc_heads: int = 6
    dec_dim: int = 192
    dec_depth: int = 4
    dec_heads: int = 3
    mlp_ratio: float = 4.0
    target_scale: float = 100.0
    out_act: str = "none"
    residual: bool = False
    l1_weight: float = 0.0
    pos_embed: str = "1d"  # "1d": VideoMAE's table over the flat token index (paper) | "3d": separable
    input_scale: float = 1.0  # encoder input = raw map x this (paper 1: raw maps)
    attn_bias: str = "none"  # "none" (paper) | "local": fixed per-head distance penalty (see local_bias)
    future_decay: float = 1.0  # loss weight of future time index k (0, 1, 2) is future_decay**k (paper 1)
    visible_weight: float = 0.0  # loss weight of the visible tokens' output against the clean maps (paper 0)

    def __post_init__(self) -> None:
        if self.out_act not in OUT_ACTS:
            raise ValueError(f"CrowdMACConfig.out_act={self.out_act!r}; valid: {list(OUT_ACTS)}")
        if self.pos_embed not in POS_EMBEDS:
            raise ValueError(f"CrowdMACConfig.pos_embed={self.pos_embed!r}; valid: {list(POS_EMBEDS)}")
        if self.attn_bias not in ATTN_BIASES:
            raise ValueError(f"CrowdMACConfig.attn_bias={self.attn_bias!r}; valid: {list(ATTN_BIASES)}")
        if not 0.0 <= self.future_decay <= 1.0:
            raise ValueError(f"CrowdMACConfig.future_decay={self.future_decay!r}; must lie in [0, 1]")
        if not self.visible_weight >= 0.0:
            raise ValueError(f"CrowdMACConfig.visible_weight={self.visible_weight!r}; must be >= 0")

    @property
    def grid(self) -> tuple[int, int, int]:
        """Token grid (T', H', W')."""
        return self.frames // self.tubelet, self.img // self.patch, self.img // self.patch

    @property
    def num_tokens(self) -> int:
        t, h, w = self.grid
        return t * h * w

    @property
    def tokens_per_time(self) -> int:
        return self.grid[1] * self.grid[2]

    @property
    def obs_time_tokens(self) -> int:
        """Number of token time indices covering the observed frames (8 / 4 = 2)."""
        return self.t_obs // self.tubelet

    @property
    def patch_dim(self) -> int:
        return self.tubelet * self.patch * self.patch

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "CrowdMACConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"CrowdMACConfig: unknown keys {sorted(unknown)}")
        return cls(**d)


CONFIGS: dict[str, CrowdMACConfig] = {
    # As published: ViT-S encoder, public-code decoder. ~23 M parameters.
    "paper": CrowdMACConfig(),
    # Chosen by measurement on the 2-core CPU (see benchmarks/speed_forecast.py and docs/speed.md).
    "small": CrowdMACConfig(enc_dim=192, enc_depth=4, enc_heads=3, dec_dim=128, dec_depth=2,
                            dec_heads=4),
    # "small" + copy-last residual and a straight-through ReLU (the earlier shipped weights; see above).
    "small_res": CrowdMACConfig(enc_dim=192, enc_depth=4, enc_heads=3, dec_dim=128, dec_depth=2,
                                dec_heads=4, residual=True, out_act="relu_st"),
    # "small_res" + what lets it learn motion on a CPU budget (input x100, separable position
    # table, local attention bias; see local_bias): the shipped CPU config.
    "small_local": CrowdMACConfig(enc_dim=192, enc_depth=4, enc_heads=3, dec_dim=128, dec_depth=2,
                                  dec_heads=4, residual=True, out_act="relu_st", input_scale=100.0,
                                  pos_embed="3d", attn_bias="local"),
    # For tests only.
    "tiny": CrowdMACConfig(enc_dim=32, enc_depth=1, enc_heads=2, dec_dim=32, dec_depth=1,
                           dec_heads=2),
}
