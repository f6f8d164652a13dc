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


def test_torch_threads_are_set_and_checked():
    from kinpred.devices import set_torch_threads

    before = torch.get_num_threads()
    try:
        set_torch_threads(1)
        assert torch.get_num_threads() == 1
        set_torch_threads(None)  # keeps the current setting
        assert torch.get_num_threads() == 1
        with pytest.raises(KinpredError, match="--threads must be at least 1"):
            set_torch_threads(0)
    finally:
        torch.set_num_threads(before)
