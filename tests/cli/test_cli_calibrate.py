"""`jaxcontinuum calibrate`: bad input (fast, in-process: every check runs before the fit)
and one end-to-end run through the installed console script on a few rows of the real
recording (slow; needs ../shared/data, read from there and never copied into the repo)."""

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _xla import subprocess_env

from jaxcontinuum import io
from jaxcontinuum.cli import main

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "opencr-ftdcr-v4"
TRAIN = DATA / "tdcr_sysid_20260511-183002_train.csv"
VAL = DATA / "tdcr_sysid_20260511-183002_val.csv"
need_data = pytest.mark.skipif(not TRAIN.exists(), reason=f"opencr-ftdcr-v4 data not found at {DATA}")

HEADER = ["timestamp", "pattern_label"] + [f"servo_{i}_mm" for i in range(1, 10)] + ["tip_x", "tip_y", "tip_z"]


def _synthetic_csv(path, rows=4, scale=1.0, header=HEADER):
    """A small opencr-format file with made-up numbers (tip ~187 mm above the base)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for k in range(rows):
            w.writerow([float(k), "pull"] + [0.1 * k] * (len(header) - 5) + [scale * 1.0, scale * 2.0, scale * 187.0])
    return path


def _rows(src, dst, n):
    """The header and the first `n` data rows of `src`, written to a temporary `dst`."""
    with open(src, newline="") as f:
        lines = [next(f) for _ in range(n + 1)]
    dst.write_text("".join(lines))
    return dst


def _run(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr().err


def test_help_lists_formats_and_units(capsys):
    assert main(["calibrate", "--help"]) == 0
    text = capsys.readouterr().out
    for word in (
        "--train",
        "--val",
        "--out",
        "--samples",
        "--time-limit",
        "--no-friction",
        "--gravity",
        "--mapping",
        "servo_<id>_mm",
        "tip_x",
        "[mm]",
        "[m]",
        "report.json",
        "robot.toml",
        "ftdcr_v4",
    ):
        assert word in text, word


def test_unknown_robot_lists_the_calibratable_ones(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv")
    code, err = _run(["calibrate", "rao2021", "--train", str(train), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "calibratable robots: ftdcr_v4" in err
    assert not (tmp_path / "o").exists()


def test_missing_file(tmp_path, capsys):
    code, err = _run(
        ["calibrate", "ftdcr_v4", "--train", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o")], capsys
    )
    assert code == 2 and "no such file" in err
    assert not (tmp_path / "o").exists()


def test_missing_column_is_named(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv", header=[h for h in HEADER if h != "servo_5_mm"])
    code, err = _run(["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o")], capsys)
    # The robot has 9 tendons; the file gives 8 servo columns.
    assert code == 2 and "9" in err and "8" in err
    assert not (tmp_path / "o").exists()


def test_unit_mistake_in_the_validation_file(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv")
    val = _synthetic_csv(tmp_path / "v.csv", scale=1000.0)  # tip 187 m away: micrometres?
    code, err = _run(
        ["calibrate", "ftdcr_v4", "--train", str(train), "--val", str(val), "--out", str(tmp_path / "o")], capsys
    )
    assert code == 2 and "unit mistake" in err and "v.csv" in err
    assert not (tmp_path / "o").exists()


def test_output_path_that_is_a_file(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv")
    (tmp_path / "o").write_text("x")
    code, err = _run(["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "is a file" in err
    code, err = _run(
        ["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "no" / "such" / "o")], capsys
    )
    assert code == 2 and "does not exist" in err


def test_an_output_that_is_a_fifo_is_refused_before_the_fit(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv")
    (tmp_path / "o").mkdir()
    os.mkfifo(tmp_path / "o" / "report.json")
    code, err = _run(["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "report.json" in err and "not a regular file" in err
    assert (tmp_path / "o" / "report.json").is_fifo()


@pytest.mark.parametrize("flag,value", [("--time-limit", "-1"), ("--samples", "0"), ("--iterations", "x")])
def test_bad_numbers(tmp_path, capsys, flag, value):
    train = _synthetic_csv(tmp_path / "t.csv")
    code, err = _run(
        ["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o"), flag, value], capsys
    )
    assert code == 2 and flag in err


def test_too_few_samples(tmp_path, capsys):
    # 6 samples give 18 coordinates for 39 parameters: refused before any solve.
    train = _synthetic_csv(tmp_path / "t.csv", rows=6)
    code, err = _run(["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "fewer measurements than parameters" in err
    assert not (tmp_path / "o").exists()


def test_unknown_mapping_lists_the_candidates(tmp_path, capsys):
    train = _synthetic_csv(tmp_path / "t.csv", rows=16)
    code, err = _run(
        ["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o"), "--mapping", "sideways"], capsys
    )
    assert code == 2 and "--mapping must be one of" in err
    for name in ("given", "mirrored", "mirrored_0_1_2", "search", "search_segments"):
        assert name in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("flag, expected", [([], False), (["--gravity"], True)])
def test_gravity_flag_reaches_the_calibration(tmp_path, capsys, monkeypatch, flag, expected):
    """`--gravity` is passed to `calibrate_command` (the fit itself is replaced: its
    physics is tested in test_ftdcr_gravity.py); without it, gravity stays off."""
    from jaxcontinuum.cli import calibrate as _calibrate_cli

    seen = {}

    def fake(*args, **kwargs):
        seen.update(kwargs)
        raise ValueError("stopped before fitting")

    monkeypatch.setattr(_calibrate_cli, "calibrate_command", fake)
    train = _synthetic_csv(tmp_path / "t.csv")
    code, err = _run(["calibrate", "ftdcr_v4", "--train", str(train), "--out", str(tmp_path / "o")] + flag, capsys)
    assert code == 2 and "stopped before fitting" in err
    assert seen["gravity"] is expected


@pytest.mark.slow
@need_data
def test_calibrate_end_to_end_console_script(tmp_path):
    exe = shutil.which("jaxcontinuum") or str(Path(sys.executable).parent / "jaxcontinuum")
    # 16 samples x 3 coordinates = 48 measurements for the 39 parameters (fewer are
    # refused as underdetermined: test_too_few_samples).
    train = _rows(TRAIN, tmp_path / "train.csv", 24)
    val = _rows(VAL, tmp_path / "val.csv", 6)
    out = tmp_path / "fit"
    env = subprocess_env(JAXCONTINUUM_CACHE_DIR="")
    proc = subprocess.run(
        [
            exe,
            "calibrate",
            "ftdcr_v4",
            "--train",
            str(train),
            "--val",
            str(val),
            "--out",
            str(out),
            "--samples",
            "16",
            "--iterations",
            "2",
            "--time-limit",
            "300",
            "--mapping",
            "given",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "validation RMSE" in proc.stdout
    names = {p.name for p in out.iterdir()}
    assert {"robot.toml", "report.json", "tip_trajectory.png", "error_histogram.png"} <= names
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".fit.")]  # temporary dir gone
    for png in ("tip_trajectory.png", "error_histogram.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = json.loads((out / "report.json").read_text())
    assert report["num_train"] == 16 and report["num_val"] == 6
    assert report["mapping"]["chosen"] == "given"
    for key in ("train_rmse_mm", "val_rmse_mm"):
        # Millimetres: a model of a 186.5 mm robot is off by more than 0 and far less than
        # its length on motions this small.
        assert 0 < report[key] < 100, (key, report[key])
    assert set(report["values"]) == set(report["std_errors"]) and report["values"]
    robot, kind = io.load_robot(out / "robot.toml")
    assert kind == "ftdcr_v4"
    assert all(np.all(np.isfinite(np.asarray(v))) for v in report["values"].values())
