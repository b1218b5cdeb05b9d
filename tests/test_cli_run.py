"""``stewart run`` and ``stewart compare`` end to end (real MuJoCo plant)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stewart.cli import main

SUMMARY_KEYS = ("plant", "controller", "duration_s", "rate_hz", "leg_rms_error_m",
                "leg_rms_error_first_2s_m", "leg_rms_error_last_5s_m",
                "pose_rms_position_error_m", "pose_rms_orientation_error_rad",
                "peak_leg_force_n", "saturated_fraction", "tracking_settling_time_s",
                "parameter_settling_time_s", "diverged", "wall_time_s")


def test_run_writes_figure_timeseries_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--duration", "2", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "leg RMS error, last 5 s" in printed and "paper-adaptive" in printed
    png = (out / "figure7.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    doc = json.loads((out / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in doc, key
    assert doc["plant"] == "mujoco" and doc["controller"] == "paper-adaptive"
    assert doc["duration_s"] == 2.0 and doc["rate_hz"] == 1000.0 and doc["diverged"] is False
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "leg0_force_applied_N" in header
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 2000
    # supervised by default (issue 9): the supervisor's events and summary are saved
    assert doc["metadata"]["supervised"] is True and (out / "events.json").exists()
    assert doc["supervisor"]["state"] == "RUNNING"


def test_run_options_reach_the_configuration(tmp_path):
    out = tmp_path / "si"
    code = main(["run", "--duration", "0.5", "--out", str(out), "--no-progress", "--units",
                 "si", "--gamma", "1e8", "--k0", "-300", "--lam", "5", "--plant", "model"])
    assert code == 0
    doc = json.loads((out / "summary.json").read_text())
    params = doc["metadata"]["controller_params"]
    assert params["units"] == "si" and params["gamma"] == 1e8 and params["lam"] == 5.0
    assert params["k0"] == [-300.0, -300.0, -300.0]
    assert doc["plant"] == "model"


def test_run_with_a_reference_file(tmp_path):
    t = np.arange(0.0, 1.0001, 0.01)
    ref = tmp_path / "ref.csv"
    rows = ["# recorded", "t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad"] + [
        f"{tk:.3f},0,0,{0.3 + 0.01 * np.sin(2 * tk):.6f},{0.1 * np.sin(2 * tk):.6f},0,0"
        for tk in t]
    ref.write_text("\n".join(rows) + "\n")
    out = tmp_path / "file"
    assert main(["run", "--reference", str(ref), "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["duration_s"] == pytest.approx(1.0)  # the file's length by default


def test_a_diverged_run_is_a_result_exit_0(tmp_path, capsys):
    """Bare loop (--no-supervise): the as-printed law runs away and the run says so;
    a diverged run is a result (exit 0, ``diverged`` in the summary), not an error."""
    out = tmp_path / "bad"
    code = main(["run", "--controller", "paper-as-printed", "--duration", "1", "--out",
                 str(out), "--no-progress", "--no-supervise"])
    assert code == 0
    assert "DIVERGED" in capsys.readouterr().err
    assert not (out / "events.json").exists()
    doc = json.loads((out / "summary.json").read_text())
    assert doc["metadata"]["supervised"] is False and doc["diverged"] is True


def test_a_plant_divergence_under_the_supervisor_exits_3(tmp_path, capsys):
    """--inject plant-divergence ends in FAULT: exit 3, as the help says (it was 1)."""
    out = tmp_path / "pd"
    code = main(["run", "--inject", "plant-divergence@0.3", "--duration", "0.6", "--out",
                 str(out), "--no-progress"])
    assert code == 3
    doc = json.loads((out / "summary.json").read_text())
    assert doc["supervisor"]["state"] == "FAULT"


@pytest.mark.parametrize("flags", [[], ["--supervise"]], ids=["default", "alias"])
def test_the_supervisor_stops_a_diverging_law(tmp_path, capsys, flags):
    """Supervised (the default; --supervise is an alias): the same law is stopped
    on its gain bound, exit code 3."""
    out = tmp_path / "stopped"
    code = main(["run", "--controller", "paper-as-printed", "--duration", "1", "--out",
                 str(out), "--no-progress", *flags])
    assert code == 3
    captured = capsys.readouterr()
    assert "supervisor STOPPED the platform" in captured.err
    assert "final state SAFE_STOP" in captured.out
    reasons = [e["reason"] for e in json.loads((out / "events.json").read_text())]
    assert reasons[:3] == ["armed", "started", "gain-limit"] and reasons[-1] == "stopped"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metadata"]["supervised"] is True
    # the supervisor's own summary, as stewart teleop writes it
    assert summary["supervisor"]["state"] == "SAFE_STOP"
    assert summary["supervisor"]["first_fault"]["reason"] == "gain-limit"
    assert summary["supervisor"]["limits"]


def test_extra_summary_entries_cannot_overwrite_the_runs_own(tmp_path):
    from stewart.errors import InputError
    from stewart.experiments import paper_config, paper_experiment

    r = paper_experiment(paper_config(duration=0.05))
    with pytest.raises(InputError, match=r"extra summary keys \['events', 'plant'\] would "
                                         "overwrite"):
        r.save(tmp_path, extra={"plant": "x", "events": []})
    r.save(tmp_path, extra={"supervisor": {"state": "RUNNING"}})
    assert json.loads((tmp_path / "summary.json").read_text())["supervisor"] == \
        {"state": "RUNNING"}


def test_bad_option_combination_is_an_error(tmp_path, capsys):
    code = main(["run", "--controller", "pid", "--gamma", "0.2", "--out", str(tmp_path)])
    assert code == 1
    assert "--gamma apply to the adaptive controllers" in capsys.readouterr().err


def test_help_has_an_example(capsys):
    for command in ("run", "compare"):
        with pytest.raises(SystemExit) as info:
            main([command, "--help"])
        assert info.value.code == 0
        text = capsys.readouterr().out
        assert "example" in text and f"stewart {command}" in text


def test_compare_writes_the_table_figure_and_sensitivity(tmp_path, capsys, monkeypatch):
    """Everything under --out; nothing relative to the working directory (it
    used to overwrite docs/sensitivity.md when run from the repository)."""
    out = tmp_path / "cmp"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    assert main(["compare", "--duration", "0.6", "--plants", "mujoco", "--out", str(out)]) == 0
    assert list(cwd.iterdir()) == []
    sens = out / "sensitivity.md"
    rows = json.loads((out / "comparison.json").read_text())
    assert {r["label"] for r in rows} == {"paper-adaptive", "paper-as-printed",
                                          "robust-adaptive", "pid", "computed-torque",
                                          "computed-torque (wrong model)"}
    assert (out / "comparison.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "comparison.csv").read_text().startswith("label,plant_kind,")
    md = sens.read_text()
    assert md.count("\n| 0.") == 9  # one row per (γ, λ)
    assert "| 0.030 | 5.000 |" in md and "| 0.300 | 20.000 |" in md


def test_inject_needs_the_supervisor(tmp_path, capsys):
    code = main(["run", "--inject", "stuck-leg@0.5", "--no-supervise", "--duration", "1",
                 "--out", str(tmp_path / "x"), "--no-progress"])
    assert code == 1  # a known error: one message, exit 1
    assert "--inject needs the supervisor" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["run", "--rate", "1e6"], "above the 10000 Hz maximum"),
    (["run", "--rate", "-5"], "must be a finite number > 0"),
    (["run", "--seed", "-1"], "must be an integer >= 0"),
    (["run", "--duration", "nan"], "must be a finite number > 0"),
    (["compare", "--jobs", "0"], "must be an integer >= 1"),
])
def test_numeric_options_are_range_checked_up_front(argv, message, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_a_rate_the_plant_cannot_step_is_refused_before_motion(tmp_path, capsys):
    """3 kHz does not divide the MuJoCo plant's 1 ms timestep: an error before
    motion (it used to end the run as 'diverged')."""
    out = tmp_path / "r"
    assert main(["run", "--rate", "3000", "--duration", "0.1", "--out", str(out),
                 "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "multiple of the MuJoCo timestep 0.001 s" in err
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("command", ["record", "calibrate"])
def test_record_and_calibrate_refuse_to_overwrite_without_force(tmp_path, capsys, command):
    out = tmp_path / "existing.file"
    out.write_text("keep me\n")
    assert main([command, "--out", str(out)]) == 1
    assert "exists; pass --force to overwrite it" in capsys.readouterr().err
    assert out.read_text() == "keep me\n"


GOOD_HEADER = "t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad"


def _ref_file(tmp_path, lines):
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _good_rows(n=6, t0=0.0):
    return [f"{t0 + 0.1 * k:.1f},0,0,0.3,0,0,0" for k in range(n)]


@pytest.mark.parametrize("lines, message", [
    (["# c", "t_s,z_m,roll_rad", *["0,0.3,0"] * 5],
     r"ref.csv line 2: the header's columns are wrong \(missing x_m, y_m, pitch_rad, yaw_rad\)"),
    (["t_s,x_m,y_m,z_m,roll_deg,pitch_rad,yaw_rad", *_good_rows()],
     r"missing roll_rad; unknown 'roll_deg'"),
    (["# one", "# two", GOOD_HEADER, *_good_rows(3), "0.3,0,0,,0,0,0", *_good_rows(2, 0.4)],
     r"ref.csv line 7: column 'z_m' is empty"),
    ([GOOD_HEADER, *_good_rows(3), "0.3,0,0,abc,0,0,0"], r"line 5: column 'z_m' is 'abc'"),
    ([GOOD_HEADER, *_good_rows(3), "0.3,0,0,nan,0,0,0"], r"line 5: column 'z_m' is nan, not"),
    ([GOOD_HEADER, *_good_rows(4), "0.3,0,0,0.3,0,0,0"],
     r"line 6: t_s = 0.3 s repeats 0.3 s \(line 5\)"),
    ([GOOD_HEADER, *_good_rows(4), "0.1,0,0,0.3,0,0,0"], r"line 6: t_s = 0.1 s goes back"),
    ([GOOD_HEADER, *_good_rows(6, 0.5)], r"spans 0.5–1 s but must start at 0 s"),
    ([GOOD_HEADER, "0,0,0,0.3,0,0"], r"line 2: 6 cells, the header \(line 1\) has 7"),
])
def test_reference_files_are_parsed_strictly(tmp_path, capsys, lines, message):
    ref = _ref_file(tmp_path, lines)
    assert main(["run", "--reference", str(ref), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 1
    import re
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_a_reference_shorter_than_the_run_is_an_error_naming_both_times(tmp_path, capsys):
    ref = _ref_file(tmp_path, [GOOD_HEADER, *_good_rows(11)])
    assert main(["run", "--reference", str(ref), "--duration", "3", "--out",
                 str(tmp_path / "o"), "--no-progress"]) == 1
    assert "spans 0–1 s but the run's --duration is 3 s" in capsys.readouterr().err


def test_run_imports_mujoco_without_its_opengl_back_end(tmp_path):
    """`stewart run` never renders with MuJoCo: its import skips the OpenGL back
    end (glfw, which starts a Python process to find its library), and the
    environment is left as the user gave it."""
    import os
    import subprocess
    import sys

    out = str(tmp_path / "r")
    code = ("import os, sys\n"
            "from stewart.cli import main\n"
            f"code = main(['run', '--duration', '0.05', '--no-progress', '--out', {out!r}])\n"
            "print('glfw' in sys.modules, 'MUJOCO_GL' in os.environ, code)\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "False False 0"
    assert (tmp_path / "r" / "timeseries.csv").is_file()
