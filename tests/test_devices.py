"""Device names resolve in one place, with one-line errors."""

import pytest
import torch

from kinpred import KinpredError
from kinpred.devices import resolve_device


def test_auto_and_cpu():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")


@pytest.mark.parametrize("name", ["gpu", "cuda:x", ""])
def test_unknown_names_are_errors(name):
    with pytest.raises(KinpredError, match="unknown device"):
        resolve_device(name)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message where torch sees no GPU")
def test_cuda_without_gpu_is_an_error():
    with pytest.raises(KinpredError, match="no CUDA GPU"):
        resolve_device("cuda:0")
