"""Motion predictors on normalized pair features: IDD / TCD (diffusion), siMLPe, Zero-Vel and Const-Vel.

``build_model(name, config, dim, token_slices, observed, future)`` builds any of them; ``MODEL_CONFIGS`` maps
each name to its config dataclass (an empty one for the parameter-free baselines).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from kinpred.errors import KinpredError
from kinpred.models.base import Predictor, StepOutput
from kinpred.models.baselines import ConstantVelocity, ZeroVelocity
from kinpred.models.diffusion import NoiseSchedule, aggregate_samples, ddim_sample, ddpm_sample
from kinpred.models.idd import IDD, IDDConfig
from kinpred.models.masks import delayed_masks, observed_mask
from kinpred.models.per_agent import PerAgentModels
from kinpred.models.simlpe import SiMLPe, SiMLPeConfig


@dataclass
class BaselineConfig:
    """Zero-Vel and Const-Vel have no parameters."""

    def validate(self, observed: int, future: int) -> None:
        """Nothing to check: any window suits a baseline."""


MODEL_CONFIGS = {"idd": IDDConfig, "simlpe": SiMLPeConfig, "zero_vel": BaselineConfig,
                 "const_vel": BaselineConfig}


def build_model(name: str, config, dim: int, token_slices: Sequence[slice], observed: int, future: int,
                agents: int = 2) -> Predictor:
    """The predictor ``name`` for windows of observed + future frames of ``agents`` agents × ``dim`` features.

    config: an instance of MODEL_CONFIGS[name] (None = its defaults). TCD is "idd" with interaction=False.
    """
    if name not in MODEL_CONFIGS:
        raise KinpredError(f"unknown model {name!r}; choose one of {', '.join(MODEL_CONFIGS)}")
    config = MODEL_CONFIGS[name]() if config is None else config
    if not isinstance(config, MODEL_CONFIGS[name]):
        raise KinpredError(f"model {name!r} needs a {MODEL_CONFIGS[name].__name__}, got {type(config).__name__}")
    if name == "idd":
        return IDD(config, dim, token_slices, observed, future, agents)
    if name == "simlpe":
        return SiMLPe(config, dim, observed, future, agents, token_slices)
    return (ZeroVelocity if name == "zero_vel" else ConstantVelocity)(dim, agents)


__all__ = ["MODEL_CONFIGS", "BaselineConfig", "ConstantVelocity", "IDD", "IDDConfig", "NoiseSchedule",
           "PerAgentModels", "Predictor", "SiMLPe", "SiMLPeConfig", "StepOutput", "ZeroVelocity",
           "aggregate_samples", "build_model", "ddim_sample", "ddpm_sample", "delayed_masks", "observed_mask"]
