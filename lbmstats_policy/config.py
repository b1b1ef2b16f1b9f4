"""Model/training configuration (a plain dataclass, stored as JSON in checkpoints)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

LANG_CONDITIONINGS = ("concat", "add")


@dataclass
class PolicyConfig:
    """Sizes of the DiT policy and the data windows it sees.

    A sample is: observations at steps t-1, t (n_obs_steps=2) and the action
    chunk a_t .. a_{t+horizon-1}; at run time the first `n_action_steps` of
    each predicted chunk are executed before replanning.
    """

    action_dim: int = 20
    horizon: int = 16
    n_obs_steps: int = 2
    n_action_steps: int = 8
    proprio_dim: int = 29
    objects_dim: int = 0  # 0: the policy does not see the privileged object state
    cameras: tuple[str, ...] = ()
    image_size: tuple[int, int] = (64, 64)
    image_encoder: str = "conv"  # "conv" (trained end to end) or "clip" (needs clip_path)
    clip_path: str = ""
    image_feat_dim: int = 64
    use_language: bool = True
    lang_dim: int = 384  # MiniLM-L6 sentence embedding size
    lang_proj_dim: int = 64
    # how the instruction enters: "concat" (its projection joins the state in the observation MLP) or
    # "add" (its own embedding, layer-normed, added to the conditioning vector as DiT adds a class label)
    lang_conditioning: str = "concat"
    d_model: int = 128
    n_layers: int = 4
    n_heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.0
    # how the network's ε̂ is formed from the DiT output F: "eps" (ε̂ = F) or "x0" (F is an x̂_0 head,
    # ε̂ = (x_k - sqrt(ᾱ_k) F) / sqrt(1-ᾱ_k)); the loss is the DDPM ε-MSE either way (see model.py)
    parametrization: str = "x0"
    obs_token: bool = True  # also feed the observation condition as an attention token (besides adaLN)
    num_train_steps: int = 100
    num_inference_steps: int = 10
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.cameras = tuple(self.cameras)
        self.image_size = tuple(self.image_size)  # type: ignore[assignment]
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model={self.d_model} is not divisible by n_heads={self.n_heads}")
        if not 1 <= self.n_action_steps <= self.horizon:
            raise ValueError(f"n_action_steps must be in [1, horizon={self.horizon}]")
        if self.parametrization not in ("eps", "x0"):
            raise ValueError(f"parametrization must be 'eps' or 'x0', got {self.parametrization!r}")
        if self.lang_conditioning not in LANG_CONDITIONINGS:
            raise ValueError(f"lang_conditioning must be one of {', '.join(LANG_CONDITIONINGS)}, "
                             f"got {self.lang_conditioning!r}")
        if self.image_encoder not in ("conv", "clip"):
            raise ValueError(f"image_encoder must be 'conv' or 'clip', got {self.image_encoder!r}")

    @property
    def state_dim(self) -> int:
        return self.proprio_dim + self.objects_dim

    def to_json(self) -> str:
        """The config as JSON text (sorted keys), as stored in a checkpoint."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "PolicyConfig":
        """The config of JSON text from `to_json` (no type checks: see `checkpoint.config_from_json`).

        Parameters
        ----------
        text : str
            JSON object text.

        Returns
        -------
        PolicyConfig
            The config.

        Raises
        ------
        ValueError
            Unknown fields.
        """
        raw = json.loads(text)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(raw) - known
        if unknown:
            raise ValueError(f"checkpoint config has unknown fields {sorted(unknown)}")
        return cls(**raw)


SMALL = dict(d_model=128, n_layers=4, n_heads=4)
# Reference "paper-size" denoiser (the LBM DiT is of this order; for benchmarks only)
PAPER = dict(d_model=768, n_layers=12, n_heads=12, image_feat_dim=512, lang_proj_dim=512)
WIDE = dict(d_model=256, n_layers=4, n_heads=8)  # small's depth at twice its width (a capacity check)
PRESETS: dict[str, dict[str, Any]] = {"small": SMALL, "wide": WIDE, "paper": PAPER}
