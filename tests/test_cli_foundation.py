"""Smoke tests of ``stewart design`` and ``stewart workspace`` (run in-process)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from stewart import load_design, paper_design
from stewart.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_design_show_default(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "show"]) == 0
    out = capsys.readouterr().out
    assert "design: paper" in out
    assert "static force, platform only       5.061 N per leg" in out  # docs/conventions.md
    assert "static force, platform + legs     12.706 N per leg" in out
    assert "paper trajectory (eqs. 33-34, ramped in from home, 10 s): VALID" in out
    assert "leg length used      270.1 … 458.0 mm" in out  # docs/conventions.md


def test_design_export_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.toml"
    assert main(["design", "export", str(path)]) == 0
    assert f"wrote {path}" in capsys.readouterr().out
    assert load_design(path).replace(name="x") == paper_design().replace(name="x")
    # refuses to overwrite without --force
    assert main(["design", "export", str(path)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err
    # edit it, export again from the edited file, and show it
    text = path.read_text().replace("actuator_force_n = 300.0", "actuator_force_n = 120.0")
    path.write_text(text)
    copy = tmp_path / "copy.toml"
    assert main(["design", "export", str(copy), "--from", str(path)]) == 0
    assert load_design(copy).actuator.force == 120.0
    assert main(["design", "show", str(copy)]) == 0
    assert "actuator limits      ±120 N" in capsys.readouterr().out


def test_design_show_reports_bad_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nstroke_m = [0.5, 0.2]\n")
    assert main(["design", "show", str(bad)]) == 1
    assert "stroke must satisfy" in capsys.readouterr().err
    assert main(["design"]) == 2  # no action: help


def _summary(out: Path, stem: str) -> dict:
    for ext in ("png", "json", "npz"):
        assert (out / f"{stem}.{ext}").is_file(), f"{stem}.{ext} missing"
    assert (out / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC
    return json.loads((out / f"{stem}.json").read_text())


def test_workspace_position(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["workspace", "--kind", "position", "--resolution", "20", "--out",
                 str(tmp_path), "--no-progress"]) == 0
    text = capsys.readouterr().out
    js = _summary(tmp_path, "workspace_position")
    data = np.load(tmp_path / "workspace_position.npz")
    n_valid = int(np.count_nonzero(data["code"] == 0))
    assert js["n_valid"] == n_valid
    assert js["volume_m3"] == pytest.approx(n_valid * 0.02 ** 3)
    assert js["resolution_m"] == 0.02 and js["reasons"][0] == "ok"
    assert f"volume   {js['volume_cm3']:.1f} ±" in text


def test_workspace_orientation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["workspace", "--kind", "orientation", "--step", "2", "--position", "0", "0",
                 "310", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    js = _summary(tmp_path, "workspace_orientation")
    assert js["position_m"] == pytest.approx([0.0, 0.0, 0.31])
    roll = js["ranges"]["roll"]
    assert roll["lower_deg"] < -30 < 30 < roll["upper_deg"]
    assert f"{roll['upper_deg']:+7.2f} deg" in text


def test_workspace_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["workspace", "--kind", "force", "--resolution", "25", "--payload-kg", "2",
                 "--payload-com", "0", "0", "40", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    js = _summary(tmp_path, "workspace_force")
    env = _summary(tmp_path, "force_envelope_paper")
    assert js["payload"]["mass_kg"] == 2.0
    assert js["payload"]["com_platform_m"] == pytest.approx([0.0, 0.0, 0.04])
    data = np.load(tmp_path / "workspace_force.npz")
    assert js["peak_force_n"] == pytest.approx(np.nanmax(data["max_abs_force_n"]))
    assert env["peak_abs_n"] < env["force_limit_n"]
    assert f"peak max |F|       {js['peak_force_n']:.1f} N" in text


def test_workspace_rejects_bad_numbers(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    assert main(["workspace", "--resolution", "0", "--out", str(tmp_path)]) == 1
    assert "--resolution must be > 0 mm" in capsys.readouterr().err
    assert main(["workspace", "--kind", "force", "--payload-kg", "nan",
                 "--out", str(tmp_path)]) == 1
    assert "must be finite" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["design"], ["design", "show"], ["design", "export"],
                                  ["workspace"]])
def test_help_has_an_example(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out and "stewart " + argv[0] in out


def test_python_dash_m_entry_point() -> None:
    proc = subprocess.run([sys.executable, "-m", "stewart", "design", "--help"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "stewart design show" in proc.stdout


# ---------------------------------------------------------------- the top-level handler


def _parser_with(func):  # type: ignore[no-untyped-def]
    import argparse

    parser = argparse.ArgumentParser(prog="stewart")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("boom").set_defaults(func=func)
    return parser


def test_an_unexpected_error_is_an_internal_error_with_a_log_not_a_traceback(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import stewart.cli as cli

    def boom(args: object) -> int:
        raise RuntimeError("kaboom")

    monkeypatch.setattr(cli, "build_parser", lambda only=None: _parser_with(boom))
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err
    assert "stewart boom: internal error (RuntimeError: kaboom)" in err
    assert "Traceback" not in err
    log = Path(err.split("the traceback is in ")[1].split(" — ")[0])
    text = log.read_text()
    assert "Traceback" in text and "kaboom" in text
    log.unlink()


def test_a_closed_stdout_is_not_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import stewart.cli as cli

    def head_closed(args: object) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "build_parser", lambda only=None: _parser_with(head_closed))
    monkeypatch.setattr(cli, "_detach_stdout", lambda: None)  # keep pytest's stdout
    assert cli.main(["boom"]) == 0


def test_dump_into_a_closed_pipe_exits_0(spawn: Callable[..., subprocess.Popen]) -> None:
    """`stewart sensor dump | head -1`: the command ends quietly, exit 0."""
    proc = spawn([sys.executable, "-m", "stewart", "sensor", "dump", "--port",
                             "emulated", "--seconds", "5"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout is not None
    proc.stdout.readline()
    proc.stdout.close()  # like `head -1`
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert b"Traceback" not in err and b"BrokenPipe" not in err


# ---------------------------------------------------------------- start-up (docs/performance.md)


def _subcommands(parser: object) -> dict[str, object]:
    import argparse

    for action in parser._actions:  # type: ignore[attr-defined]
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_the_command_given_first_is_the_only_one_registered() -> None:
    import stewart.cli as cli

    full = _subcommands(cli.build_parser())
    assert len(full) >= 10
    for module in cli.COMMAND_MODULES:
        name = module.replace("_", "-")
        assert name in full, name  # each module registers its command under that name
        assert cli._command_named([name, "--help"]) == module
        one = _subcommands(cli.build_parser(module))
        assert name in one and set(one) < set(full)  # (sensor also registers record, ...)
        for command, sub in one.items():
            # the same arguments, help and usage as in the full parser
            assert sub.format_help() == full[command].format_help(), command  # type: ignore[attr-defined]


@pytest.mark.parametrize("argv", [[], ["--help"], ["--version", "run"], ["export_mjcf"],
                                  ["nonsense"], ["-h", "run"]])
def test_without_a_command_first_every_command_is_registered(argv: list[str]) -> None:
    import stewart.cli as cli

    assert cli._command_named(argv) is None


def test_a_misspelt_command_still_lists_every_command(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["rnu"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'rnu'" in err and "'run'" in err and "'teleop'" in err


def test_the_interpreter_exit_skips_the_collection_of_what_a_command_left() -> None:
    """main() freezes the garbage collector's objects at exit, after the exit
    handlers registered before it (they run last in, first out)."""
    code = ("import atexit, gc\n"
            "atexit.register(lambda: print('frozen at exit:', gc.get_freeze_count() > 0))\n"
            "from stewart.cli import main\n"
            "print('frozen before exit:', gc.get_freeze_count() > 0)\n"
            "main(['design', 'show'])\n"
            "main(['design', 'show'])\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "frozen before exit: False" in proc.stdout
    assert proc.stdout.rstrip().endswith("frozen at exit: True")
