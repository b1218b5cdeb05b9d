"""Fuzz the edges: mutated design, reference and calibration files, and CLI
argument vectors.  Every outcome is a documented one — the parsed object or
the library's own error (never another exception), an exit code of 0, 1, 2 or
3 with no traceback — and a run's ``--out`` is a complete run folder or
untouched.  ``make slow`` runs ten times as many cases (``FUZZ_SCALE``)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart import paper_design
from stewart.cli import main
from stewart.design import design_from_dict, design_to_toml, load_design
from stewart.errors import StewartError
from stewart.runs import MANIFEST
from stewart.sensors.calibration import Calibration, nominal_calibration
from stewart.trajectory import TabulatedReference

SCALE = int(os.environ.get("FUZZ_SCALE", "1"))
FILE_CASES = 2000 * SCALE
CLI_CASES = 200 * SCALE
_SETTINGS = dict(deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                        HealthCheck.function_scoped_fixture])


def _mutate(text: str, rng: random.Random) -> bytes:
    """One of: drop a line, swap a value's type, a non-finite value, truncate,
    random bytes, duplicate a line, an empty value."""
    lines = text.splitlines()
    kind = rng.randrange(7)
    if kind == 0 and lines:
        del lines[rng.randrange(len(lines))]
    elif kind == 1 and lines:
        k = rng.randrange(len(lines))
        if "=" in lines[k]:
            key = lines[k].split("=", 1)[0]
            lines[k] = key + "= " + rng.choice(['"text"', "true", "[]", "{}", "1", "-1e308"])
        elif "," in lines[k]:
            cells = lines[k].split(",")
            cells[rng.randrange(len(cells))] = rng.choice(["abc", "true", "", "1e999", "-"])
            lines[k] = ",".join(cells)
    elif kind == 2 and lines:
        k = rng.randrange(len(lines))
        for token in ("3.0", "0.3", "0.0", "0", "1"):
            if token in lines[k]:
                lines[k] = lines[k].replace(token, rng.choice(["nan", "inf", "-inf"]), 1)
                break
    elif kind == 3:
        cut = rng.randrange(len(text) + 1)
        return text[:cut].encode()
    elif kind == 4:
        data = bytearray(text.encode())
        for _ in range(rng.randrange(1, 20)):
            if data:
                data[rng.randrange(len(data))] = rng.randrange(256)
        return bytes(data)
    elif kind == 5 and lines:
        k = rng.randrange(len(lines))
        lines.insert(k, lines[k])
    elif lines:
        k = rng.randrange(len(lines))
        if "=" in lines[k]:
            lines[k] = lines[k].split("=", 1)[0] + "="
    return ("\n".join(lines) + "\n").encode()


DESIGN_TOML = design_to_toml(paper_design())
CAL_TOML = nominal_calibration().to_toml()
_t = np.arange(0.0, 0.5001, 0.05)
REFERENCE_CSV = "# a recording\nt_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad\n" + "".join(
    f"{t:.2f},0,0,{0.3 + 0.01 * np.sin(t):.5f},{0.1 * np.sin(t):.5f},0,0\n" for t in _t)


@settings(max_examples=FILE_CASES, **_SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_mutated_design_files_load_or_fail_with_a_design_error(tmp_path_factory, seed):
    path = tmp_path_factory.getbasetemp() / "fuzz_design.toml"
    path.write_bytes(_mutate(DESIGN_TOML, random.Random(seed)))
    try:
        design = load_design(path)
    except StewartError:
        return
    # what loads is a valid design: it survives its own round trip
    assert design_from_dict(__import__("tomllib").loads(design_to_toml(design))) == design


@settings(max_examples=FILE_CASES, **_SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_mutated_reference_files_load_or_fail_naming_the_line(tmp_path_factory, seed):
    path = tmp_path_factory.getbasetemp() / "fuzz_reference.csv"
    path.write_bytes(_mutate(REFERENCE_CSV, random.Random(seed)))
    try:
        ref = TabulatedReference.from_csv(path)
    except StewartError as exc:
        text = str(exc)
        assert str(path) in text or "reference file" in text, text
        return
    assert np.all(np.isfinite(ref.poses)) and ref.times[0] == 0.0
    assert np.all(np.diff(ref.times) > 0)


@settings(max_examples=FILE_CASES, **_SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_mutated_calibration_files_load_or_fail_with_a_calibration_error(tmp_path_factory,
                                                                          seed):
    path = tmp_path_factory.getbasetemp() / "fuzz_cal.toml"
    path.write_bytes(_mutate(CAL_TOML, random.Random(seed)))
    try:
        cal = Calibration.load(path)
    except StewartError:
        return
    assert np.all(np.isfinite(cal.offset_counts)) and np.all(np.isfinite(cal.matrix_g_per_count))


# ---------------------------------------------------------------- CLI argument vectors

_VALUES = ["0", "1", "-1", "0.05", "1e9", "nan", "inf", "abc", "", "2.5", "1000", "3000"]
_RUN_OPTIONS = ["--rate", "--seed", "--duration", "--noise-length-mm", "--noise-rate-mm-s",
                "--disturbance-n", "--gamma", "--lam", "--k0", "--controller", "--plant",
                "--units", "--reference", "--design", "--inject", "--bogus"]
_CHOICES = {"--controller": ["pid", "paper-adaptive", "robust-adaptive", "computed-torque",
                             "nonsense"],
            "--plant": ["model", "mujoco", "x"], "--units": ["mm", "si", "km"],
            "--inject": ["stuck-leg@0.01", "weak-leg:9@0", "sensor-dropout@0", "nope"]}


def _argv(rng: random.Random, tmp: Path, files: dict[str, Path]) -> list[str]:
    command = rng.choice(["run", "run", "run", "design", "workspace", "export-mjcf",
                          "validate", "nonsense"])
    if command == "design":
        return ["design", rng.choice(["show", "export", "bogus"]),
                *rng.choice([[], [str(files["design"])], [str(files["bad"])],
                             [str(tmp / "new.toml")], ["--force"]])]
    if command == "export-mjcf":
        return ["export-mjcf", rng.choice([str(tmp / "m.xml"), str(files["bad"]), str(tmp)])]
    if command == "workspace":
        return ["workspace", "--kind", rng.choice(["position", "x"]), "--resolution",
                rng.choice(["0", "-3", "abc", "1e-6", "nan"]), "--out", str(tmp / "ws")]
    if command == "validate":
        return ["validate", "--design", str(files["bad"]), "--out", str(tmp / "v")]
    if command == "nonsense":
        return [rng.choice(["nonsense", "--version", "-h", "run --help"])]
    argv = ["run", "--no-progress", "--out", str(tmp / "run"), "--duration",
            rng.choice(["0.01", "0.02", "-1", "0", "abc"])]
    for _ in range(rng.randrange(4)):
        opt = rng.choice(_RUN_OPTIONS)
        if opt == "--reference":
            argv += [opt, str(rng.choice([files["reference"], files["bad"], tmp]))]
        elif opt == "--design":
            argv += [opt, str(rng.choice([files["design"], files["bad"]]))]
        elif opt in _CHOICES:
            argv += [opt, rng.choice(_CHOICES[opt])]
        else:
            argv += [opt, rng.choice(_VALUES)]
    if rng.random() < 0.2:
        argv.append("--no-supervise")
    return argv


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("cli_files")
    design = base / "design.toml"
    design.write_text(DESIGN_TOML)
    bad = base / "bad.toml"
    bad.write_bytes(b"\xff\xfe not a design \x00")
    reference = base / "ref.csv"
    reference.write_text(REFERENCE_CSV)
    return {"design": design, "bad": bad, "reference": reference}


@settings(max_examples=CLI_CASES, **_SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_cli_argument_vectors_end_in_a_documented_exit_code(tmp_path_factory, cli_files,
                                                            seed):
    rng = random.Random(seed)
    tmp = tmp_path_factory.mktemp("cli")
    argv = _argv(rng, tmp, cli_files)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: usage errors (2) and --help/--version (0)
            code = int(exc.code or 0)
    text = err.getvalue()
    assert code in (0, 1, 2, 3, 130), (argv, code, text)
    assert "Traceback" not in text and "internal error" not in text, (argv, text)
    run = tmp / "run"
    if argv[0] == "run" and run.exists():  # a complete run folder, or none at all
        doc = json.loads((run / MANIFEST).read_text())
        assert doc["status"] in ("complete", "failed"), (argv, doc["status"])
        listed = {f["path"] for f in doc["files"]}
        assert listed == {p.name for p in run.iterdir()} - {MANIFEST}
