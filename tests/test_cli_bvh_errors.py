"""Bad BVH input through the command line: exit code 2, one stderr line naming the file (and line), no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from kinpred.cli import main

VALID = """\
HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 1 2 3 4 5 6
1 90 0 1 2 3 4 5 6
2 90 0 1 2 3 4 5 6
"""
LINES = VALID.splitlines()


def line_of(text: str) -> int:
    """1-based number of the first line of VALID that starts with ``text`` (after indentation)."""
    return next(number for number, line in enumerate(LINES, start=1) if line.strip().startswith(text))


def replace_line(number: int, new: str) -> str:
    return "\n".join(LINES[:number - 1] + [new] + LINES[number:]) + "\n"


# name -> (file text, the line the error must name or None, a phrase the message must contain)
CASES = {
    "hierarchy_cut": ("\n".join(LINES[:9]) + "\n", 9, "truncated file"),
    "unclosed_block": ("\n".join(LINES[:13] + LINES[15:]) + "\n", line_of("MOTION") - 2, "unclosed"),
    "fewer_rows_than_frames": ("\n".join(LINES[:-1]) + "\n", line_of("Frames:"), "truncated file"),
    "more_rows_than_frames": (VALID + LINES[-1] + "\n", line_of("Frames:"), "file has 4 motion rows"),
    "channel_count": (replace_line(9, "\t\tCHANNELS 3 Zrotation Xrotation"), 9, "CHANNELS 3 lists 2"),
    "row_value_count": (replace_line(20, "1 90 0 1 2 3 4 5"), 20, "8 values"),
    "non_numeric": (replace_line(21, "2 90 zero 1 2 3 4 5 6"), 21, "non-numeric"),
    "nan": (replace_line(19, "0 90 0 nan 2 3 4 5 6"), 19, "non-finite"),
    "inf": (replace_line(20, "1 90 0 1 2 3 4 inf 6"), 20, "non-finite"),
    "offset_text": (replace_line(8, "\t\tOFFSET 0 ten 0"), 8, "non-numeric"),
    "unknown_channel": (replace_line(9, "\t\tCHANNELS 3 Zrotation Xrotation Wrotation"), 9, "unknown channel name"),
    "repeated_axis": (replace_line(9, "\t\tCHANNELS 3 Zrotation Xrotation Xrotation"), 9, "one X, Y and Z"),
    "two_end_sites": ("\n".join(LINES[:13] + LINES[9:13] + LINES[13:]) + "\n", 14, "more than one End Site"),
    "joint_before_channels": ("\n".join(LINES[:4] + LINES[5:]) + "\n", 5, "JOINT must follow"),
    "not_bvh": ("hello\n" + VALID, 1, "not a BVH file"),
    "bad_frame_time": (replace_line(18, "Frame Time: 0"), 18, "Frame Time"),
}


def run_inspect(capsys, *argv: str) -> tuple[int, list[str]]:
    code = main(["inspect", *argv])
    captured = capsys.readouterr()
    return code, captured.err.splitlines()


def test_the_valid_file_is_accepted(tmp_path, capsys):
    path = tmp_path / "valid.bvh"
    path.write_text(VALID)
    code, err = run_inspect(capsys, str(path), "--unit", "cm")
    assert (code, err) == (0, [])


@pytest.mark.parametrize("case", CASES)
def test_bad_file_exits_2_with_one_line_naming_file_and_line(tmp_path, capsys, case):
    text, line, phrase = CASES[case]
    path = tmp_path / f"{case}.bvh"
    path.write_text(text)
    code, err = run_inspect(capsys, str(path))
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith(f"kinpred inspect: {path}:{line}: "), err[0]
    assert phrase in err[0]


def test_missing_file_and_unknown_unit(tmp_path, capsys):
    missing = tmp_path / "nowhere.bvh"
    code, err = run_inspect(capsys, str(missing))
    assert (code, err) == (2, [f"kinpred inspect: {missing}: no such file"])
    path = tmp_path / "valid.bvh"
    path.write_text(VALID)
    code, err = run_inspect(capsys, str(path), "--unit", "furlong")
    assert code == 2 and len(err) == 1 and "unknown unit 'furlong'" in err[0]


def test_installed_command_reports_bad_input_without_traceback(tmp_path):
    text, line, _ = CASES["row_value_count"]
    path = tmp_path / "bad.bvh"
    path.write_text(text.replace("\n", "\r\n"))  # CRLF must not shift line numbers
    command = Path(sys.executable).with_name("kinpred")
    assert command.exists(), f"console script not installed next to {sys.executable}"
    result = subprocess.run([str(command), "inspect", str(path)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.splitlines() == [f"kinpred inspect: {path}:{line}: motion row has 8 values; "
                                          "the HIERARCHY declares 9 channels"]
