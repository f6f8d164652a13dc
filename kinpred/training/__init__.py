"""Run configs (TOML), the trainer, atomic checkpoints, DDP, and loaded runs that predict."""

from kinpred.training.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from kinpred.training.config import (DataConfig, RepresentationConfig, RunConfig, SampleConfig, TrainConfig,
                                     load_config, save_config)
from kinpred.training.run import Run, baseline_run, load_run
from kinpred.training.trainer import TrainingDiverged, train

__all__ = ["CHECKPOINT_NAME", "DataConfig", "RepresentationConfig", "Run", "RunConfig", "SampleConfig",
           "TrainConfig", "TrainingDiverged", "baseline_run", "load_checkpoint", "load_config", "load_run",
           "save_checkpoint", "save_config", "train"]
