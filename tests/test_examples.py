"""Every example runs and prints what it promises (smoke tests, real code paths)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_kinematics_tour(capsys: pytest.CaptureFixture[str]) -> None:
    runpy.run_path(str(EXAMPLES / "kinematics_tour.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "converged=True" in out
    assert "pose valid: True" in out
    assert "stroke" in out  # the 200 mm higher pose is rejected by the stroke limit


def test_paper_experiment_short(capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["paper_experiment.py", "1.0"])
    runpy.run_path(str(EXAMPLES / "paper_experiment.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "diverged                     False" in out


def test_custom_design_dynamics(capsys: pytest.CaptureFixture[str]) -> None:
    runpy.run_path(str(EXAMPLES / "custom_design_dynamics.py"), run_name="__main__")
    out = capsys.readouterr().out
    diff = float(out.rsplit("=", 1)[1].split()[0])
    assert diff <= 1e-6
