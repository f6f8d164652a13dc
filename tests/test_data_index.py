"""Dataset index, manifest and `kinpred index` / `kinpred inspect DIR` on tiny written datasets."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from data_builders import BASE_OFFSETS, take_file_names, write_person, write_take

from kinpred.cli import main
from kinpred.data.index import MAX_TRIM_FRAMES, index_dataset
from kinpred.data.inspect import inspect_dataset
from kinpred.data.manifest import MANIFEST_COLUMNS, Take, read_manifest, write_manifest
from kinpred.errors import KinpredError
from kinpred.skeleton.skeleton import Skeleton


@pytest.fixture(scope="module")
def written_dataset(tmp_path_factory):
    """Four good takes: CG/CR names, a misspelled initial, the older P1/P2 tags, a task 3 take."""
    root = tmp_path_factory.mktemp("dataset")
    rng = np.random.default_rng(0)
    write_take(root, "AA-RM", "AA", "RM", "ChairLever", 1, rng, frames=300)
    write_take(root, "BC-LP", "BC", "LP", "BedHug", 2, rng, frames=250)
    write_take(root, "SC-PH", "SC", "PH", "SideAssist", 3, rng, frames=260, tags=("P1", "P2"), date=None)
    write_take(root, "FL-OR", "FL", "OR", "FloorFullAssist", 1, rng, frames=240)
    return root


@pytest.fixture
def dataset(written_dataset, tmp_path):
    """A fresh copy of the written dataset for each test (tests add files and manifests to it)."""
    return Path(shutil.copytree(written_dataset, tmp_path / "dataset"))


def _by_pair(takes):
    return {take.pair: take for take in takes}


def test_index_reads_roles_tasks_and_frames_from_names(dataset):
    result = index_dataset(dataset)
    takes = _by_pair(result.takes)
    assert sorted(takes) == ["AA-RM", "BC-LPR", "FL-OR", "SC-PH"]
    assert takes["AA-RM"] == Take(1, "lever", "AA-RM", "ChairLever_Take 1 [2023-07-26]",
                                  "AA-RM/AA(CG)_RM(CR)_ChairLever_Take 1 [2023-07-26]_AA_50.bvh",
                                  "AA-RM/AA(CG)_RM(CR)_ChairLever_Take 1 [2023-07-26]_RM_50.bvh", 300, 120.0)
    assert (takes["BC-LPR"].task, takes["BC-LPR"].maneuver, takes["BC-LPR"].frames) == (2, "front_assist", 250)
    assert takes["SC-PH"].cg_file.endswith("_SC_50.bvh") and takes["SC-PH"].cr_file.endswith("_PH_50.bvh")
    assert (takes["FL-OR"].task, takes["FL-OR"].maneuver) == (3, "full_assist")
    assert result.skipped == [] and not result.from_manifest
    # "SideAssist" names no task: default task 1, with one warning saying so.
    assert (takes["SC-PH"].task, takes["SC-PH"].maneuver) == (1, "side_assist")
    assert len(result.warnings) == 1 and "'SideAssist'" in result.warnings[0]


def test_manifest_round_trip(dataset):
    takes = index_dataset(dataset).takes
    write_manifest(dataset / "manifest.csv", takes)
    with open(dataset / "manifest.csv", newline="") as file:
        rows = list(csv.reader(file))
    assert tuple(rows[0]) == MANIFEST_COLUMNS
    assert rows[1][:4] == ["1", "lever", "AA-RM", "ChairLever_Take 1 [2023-07-26]"] and rows[1][6:] == ["300", "120"]
    assert read_manifest(dataset / "manifest.csv") == takes


def test_cli_writes_manifest_and_then_treats_it_as_authoritative(dataset, capsys):
    assert main(["index", str(dataset)]) == 0
    manifest = dataset / "manifest.csv"
    text = manifest.read_text()
    # The user corrects the SideAssist take (really task 2) and trims the lever take by hand.
    text = text.replace("1,side_assist,SC-PH", "2,side_assist,SC-PH").replace(",300,120", ",290,120")
    manifest.write_text(text)
    result = index_dataset(dataset)
    takes = _by_pair(result.takes)
    assert result.from_manifest and result.warnings == []
    assert (takes["SC-PH"].task, takes["AA-RM"].frames) == (2, 290)
    assert main(["index", str(dataset)]) == 0
    assert manifest.read_text() == text  # left as the user wrote it
    assert main(["index", str(dataset), "--rebuild"]) == 0
    assert _by_pair(read_manifest(manifest))["SC-PH"].task == 1


def test_manifest_rows_are_validated_with_their_line(dataset):
    write_manifest(dataset / "manifest.csv", index_dataset(dataset).takes)
    lines = (dataset / "manifest.csv").read_text().splitlines()
    bad_rows = {"task": lines[2].replace("2,front_assist", "5,front_assist", 1),
                "maneuver": lines[2].replace("front_assist", "lever", 1),
                "file": lines[2].replace("_LP_50.bvh", "_XX_50.bvh"),
                "frames": lines[2].replace(",250,", ",-3,")}
    for problem, row in bad_rows.items():
        (dataset / "manifest.csv").write_text("\n".join(lines[:2] + [row] + lines[3:]) + "\n")
        with pytest.raises(KinpredError) as error:
            index_dataset(dataset)
        assert error.value.line == 3 and error.value.path.endswith("manifest.csv"), problem
    (dataset / "manifest.csv").write_text("\n".join(lines + [lines[1]]) + "\n")
    with pytest.raises(KinpredError, match="listed twice"):
        read_manifest(dataset / "manifest.csv")


def test_manifest_frames_beyond_the_files_are_refused(dataset):
    write_manifest(dataset / "manifest.csv", index_dataset(dataset).takes)
    manifest = dataset / "manifest.csv"
    manifest.write_text(manifest.read_text().replace(",300,120", ",301,120"))
    with pytest.raises(KinpredError, match="AA-RM.*301 frames"):
        index_dataset(dataset)


def _wrong_skeleton() -> Skeleton:
    names = ("Hips", "Spine", "Head")
    return Skeleton(names, (-1, 0, 1), BASE_OFFSETS[:3], ("ZXY",) * 3)


@pytest.mark.parametrize("fault, reason", [
    ("missing_role", "0 CR files"),
    ("fps", "frame rates differ"),
    ("skeleton", "21-joint"),
    ("frames", f"differ by {MAX_TRIM_FRAMES + 1}"),
])
def test_a_bad_take_stops_the_index_or_is_listed_as_skipped(dataset, capsys, fault, reason):
    rng = np.random.default_rng(1)
    kwargs = {"fps": dict(cr_fps=100.0), "skeleton": dict(cr_skeleton=_wrong_skeleton()),
              "frames": dict(cr_frames=200 + MAX_TRIM_FRAMES + 1)}.get(fault, {})
    cg, cr = write_take(dataset, "GR-JW", "GR", "JW", "ChairHug", 4, rng, frames=200, **kwargs)
    if fault == "missing_role":
        cr.path.unlink()
    with pytest.raises(KinpredError, match=f"GR-JW/ChairHug_Take 4 .*{reason}"):
        index_dataset(dataset)
    assert main(["index", str(dataset)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "GR-JW/ChairHug_Take 4" in error and reason in error
    assert not (dataset / "manifest.csv").exists()

    result = index_dataset(dataset, skip_bad=True)
    assert [name for name, _ in result.skipped] == ["GR-JW/ChairHug_Take 4 [2023-07-26]"]
    assert reason in result.skipped[0][1] and len(result.takes) == 4
    assert main(["index", str(dataset), "--skip-bad"]) == 0
    captured = capsys.readouterr()
    assert "skipped GR-JW/ChairHug_Take 4" in captured.err and "1 skipped" in captured.out
    assert len(read_manifest(dataset / "manifest.csv")) == 4


def test_a_few_frames_difference_is_trimmed_with_a_warning(dataset):
    write_take(dataset, "GR-JW", "GR", "JW", "ChairHug", 4, np.random.default_rng(2), frames=200,
               cr_frames=200 + MAX_TRIM_FRAMES)
    result = index_dataset(dataset)
    assert _by_pair(result.takes)["GR-JW"].frames == 200
    assert any("GR-JW" in w and f"differ by {MAX_TRIM_FRAMES}" in w and "trimmed to 200" in w
               for w in result.warnings)


def test_unparseable_or_stray_files_are_never_dropped_silently(dataset):
    rng = np.random.default_rng(3)
    write_person(dataset / "AA-RM" / "calibration.bvh", rng, 10)
    write_person(dataset / take_file_names("AA", "RM", "ChairLever", 9)[0], rng, 10)
    with pytest.raises(KinpredError, match=r"^file AA\(CG\).*_AA_50.bvh: BVH file outside a pair folder"):
        index_dataset(dataset)
    skipped = dict(index_dataset(dataset, skip_bad=True).skipped)
    assert "not in the HHI-Assist pattern" in skipped["AA-RM/calibration.bvh"]
    assert "outside a pair folder" in skipped["AA(CG)_RM(CR)_ChairLever_Take 9 [2023-07-26]_AA_50.bvh"]


def test_files_missing_from_an_existing_manifest_are_reported(dataset):
    write_manifest(dataset / "manifest.csv", index_dataset(dataset).takes[:3])
    result = index_dataset(dataset)
    assert len(result.takes) == 3 and any("2 BVH files are not in manifest.csv" in w for w in result.warnings)


def test_inspect_dataset_counts(dataset, capsys):
    info = inspect_dataset(dataset)
    assert info["takes"] == 4 and info["pairs"] == {"AA-RM": 1, "BC-LPR": 1, "FL-OR": 1, "SC-PH": 1}
    assert info["tasks"]["1"]["maneuvers"] == {"side_assist": 1, "lever": 1}
    # Durations (frames - 1) / 120 of the two task 1 takes: 299/120 and 259/120 s.
    assert info["tasks"]["1"]["duration_s"] == pytest.approx({"mean": 279 / 120, "min": 259 / 120,
                                                              "max": 299 / 120})
    # 300 frames -> 60 at 24 fps -> starts 0..12 by 3 = 5 windows; 260 -> 52 -> 2; 250 -> 50 -> 1; 240 -> 48 -> 1.
    assert info["splits"]["train"]["windows"] == 5 + 1
    assert info["splits"]["val"]["windows"] == 2 and info["splits"]["test"]["takes"] == 0
    assert info["splits"]["generalization_test"]["windows"] == 1
    assert info["splits"]["train"]["windows_official_formula"] == 1 + 1
    assert main(["inspect", str(dataset), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["splits"]["train"]["windows"] == 6
    assert main(["inspect", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "4 takes, 4 pairs" in out and "task 1 sit-to-stand: 2 takes" in out
