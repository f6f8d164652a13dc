"""The generator's tiny output reads back through the index exactly as its manifest says."""

import pytest

from kinpred.data import synth
from kinpred.data.index import index_dataset
from kinpred.data.manifest import read_manifest
from kinpred.data.splits import split_takes
from kinpred.data.windows import load_windows


@pytest.mark.slow
def test_tiny_dataset_indexes_from_names_as_its_manifest_says(tmp_path):
    root = tmp_path / "tiny"
    synth.generate_dataset(root, "tiny", progress=False)
    written = read_manifest(root / "manifest.csv")
    checked = index_dataset(root)
    assert checked.from_manifest and checked.skipped == [] and checked.warnings == []
    from_names = index_dataset(root, use_manifest=False)
    assert from_names.skipped == [] and from_names.warnings == []
    assert sorted(from_names.takes, key=str) == sorted(written, key=str)
    # Windows: T = (frames - 1) // 5 + 1 at 24 fps, floor((T - 48) / 3) + 1 windows per take.
    expected = sum(((take.frames - 1) // 5 + 1 - 48) // 3 + 1 for take in split_takes(written, "train"))
    assert len(load_windows(root, "train", progress=False)) == expected > 0
