"""Run configs: TOML round trip, errors naming the file and the key, and every shipped config loads."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from kinpred.errors import KinpredError
from kinpred.losses import LossWeights
from kinpred.models import IDDConfig, SiMLPeConfig
from kinpred.training import DataConfig, RunConfig, TrainConfig, load_config, save_config
from kinpred.training.config import dumps_toml

CONFIGS = sorted((Path(__file__).parents[1] / "configs").glob("**/*.toml"))
RUN_CONFIGS = [path for path in CONFIGS if "experiments" not in path.parts and "skeletons" not in path.parts]


def write(tmp_path, text: str) -> Path:
    path = tmp_path / "run.toml"
    path.write_text(text)
    return path


def test_minimal_file_takes_every_default(tmp_path):
    config = load_config(write(tmp_path, '[model]\nname = "idd"\n'))
    assert config.train == TrainConfig() and config.data == DataConfig()
    assert config.model == IDDConfig() and config.losses == LossWeights()
    assert (config.train.lr, config.train.weight_decay, config.train.milestones) == (1e-3, 1e-5, (0.75, 0.9))


def test_save_then_load_gives_the_same_config(tmp_path):
    config = RunConfig(name='odd "name"', seed=7,
                       data=DataConfig(delayed=True, max_train_windows=100, train_split="generalization_train"),
                       model_name="simlpe", model=SiMLPeConfig(blocks=3, dct=False),
                       losses=LossWeights(fk_position=0.5), train=TrainConfig(epochs=4, milestones=(0.5,)))
    path = save_config(config, tmp_path / "saved.toml")
    assert load_config(path) == config
    # The file is plain TOML that the standard library reads.
    document = tomllib.loads(path.read_text())
    assert document["model"] == {"name": "simlpe", "blocks": 3, "dct": False, "residual": True, "velocity": True,
                                 "loss": "joint_l2"}
    assert document["data"]["max_train_windows"] == 100 and "max_val_windows" not in document["data"]


def test_none_values_are_left_out_and_load_as_none(tmp_path):
    config = RunConfig(model=IDDConfig(), data=DataConfig(max_val_windows=None))
    path = save_config(config, tmp_path / "saved.toml")
    assert "max_val_windows" not in path.read_text()
    assert load_config(path).data.max_val_windows is None
    # A None whose default is not None could not be read back: refused rather than silently changed.
    with pytest.raises(KinpredError, match="cannot save DataConfig.observed = None"):
        save_config(RunConfig(model=IDDConfig(), data=DataConfig(observed=None)), tmp_path / "bad.toml")


@pytest.mark.parametrize("text, message", [
    ('[model]\nname = "idd"\nblokcs = 2\n', "unknown key model.blokcs"),
    ('[train]\nepochz = 2\n', "unknown key train.epochz"),
    ('[trian]\nepochs = 2\n', "unknown key 'trian'"),
    ('[train]\nepochs = "ten"\n', "train.epochs must be an integer"),
    ('[train]\nepochs = true\n', "train.epochs must be an integer"),
    ('[train]\nepochs = 0\n', "train.epochs must be at least 1"),
    ('[train]\nlr = "fast"\n', "train.lr must be a number"),
    ('[train]\nmilestones = [0.9, 0.5]\n', "train.milestones must be increasing"),
    ('[representation]\nname = "euler"\n', "representation.name must be one of"),
    ('[representation]\nrotations = "global"\n', "representation.rotations: the position representation"),
    ('[representation]\njoint_positions = true\n', "representation.joint_positions: the position representation"),
    ('[representation]\nname = "rot6d"\nrotations = "world"\n', "representation.rotations must be one of"),
    ('[sample]\nsampler = "plms"\n', "sample.sampler must be one of"),
    ('[data]\nmax_train_windows = 1.5\n', "data.max_train_windows must be int"),
    ('[data]\npartners = "nobody"\n', "data.partners must be one of 'recorded', 'strangers'"),
    ('[model]\nname = "gpt"\n', "model.name must be one of"),
    # model values are checked when the config is read (not after the data are loaded), against its window
    ('[model]\nname = "idd"\nmean_path_width = 0\n', "idd: mean_path_width must be > 0"),
    ('[model]\nname = "simlpe"\nblocks = 0\n', "simlpe: blocks must be >= 1"),
    ('[data]\nobserved = 10\nfuture = 20\n[model]\nname = "simlpe"\n', "future 20 > observed 10"),
    ('[data]\nfuture = 6\n[model]\nname = "idd"\ntime_basis = "future"\nmean_path_blocks = 2\ndct_coefficients = 8\n',
     r"dct_coefficients must be in \[1, 6\] with time_basis 'future'"),
    ('[losses]\nfk_position = -1.0\n', "fk_position must be a finite number >= 0"),
    ('seed = 1.5\n', "seed must be an integer"),
    ('[train\nepochs = 2\n', "not valid TOML"),
])
def test_bad_config_names_the_file_and_the_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(KinpredError, match=message) as error:
        load_config(path)
    assert error.value.path == str(path) and str(path) in str(error.value)


def test_integers_are_accepted_for_floats(tmp_path):
    config = load_config(write(tmp_path, "[train]\nlr = 1\ngrad_clip = 2\n"))
    assert config.train.lr == 1.0 and isinstance(config.train.lr, float) and config.train.grad_clip == 2.0


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(KinpredError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")


def test_toml_writer_escapes_strings_and_writes_special_floats():
    text = dumps_toml({"name": 'a "b"\\c\n', "t": {"x": float("inf"), "y": [1, 2.5], "z": False}})
    assert tomllib.loads(text) == {"name": 'a "b"\\c\n', "t": {"x": float("inf"), "y": [1, 2.5], "z": False}}


@pytest.mark.parametrize("path", RUN_CONFIGS, ids=lambda p: str(p.relative_to(p.parents[1])))
def test_every_shipped_config_loads_and_round_trips(path, tmp_path):
    config = load_config(path)
    assert config.name == path.stem
    assert load_config(save_config(config, tmp_path / "again.toml")) == config


def test_paper_config_is_the_papers_model():
    config = load_config(Path(__file__).parents[1] / "configs" / "idd_paper.toml")
    paper = IDDConfig(blocks=4, channels=64, heads=8, ff=64, step_embedding=128, frame_embedding=128,
                      feature_embedding=16, schedule="cosine", steps=50, tokens="scalar", time_basis="frames")
    assert dataclasses.replace(config.model, dropout=paper.dropout, dct_coefficients=paper.dct_coefficients) == paper
    assert config.representation.name == "position" and config.train == TrainConfig()
