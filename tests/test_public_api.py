"""The public surface: every exported name resolves, errors keep their built-ins."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import stewart
from stewart import errors


def _public_modules() -> list[str]:
    """Every module of the package except private ones and ``__main__``."""
    names = ["stewart"]
    for info in pkgutil.walk_packages(stewart.__path__, "stewart."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


MODULES = _public_modules()


def test_the_module_list_is_complete() -> None:
    # a guard on the walk itself: these must be among the modules checked below
    for name in ("stewart.design", "stewart.plants.base", "stewart.plants.mujoco",
                 "stewart.safety", "stewart.sensors.calibration", "stewart.commands.run",
                 "stewart.cli", "stewart.experiments", "stewart.checks", "stewart.kernels",
                 "stewart.plants.mjcf", "stewart.plants.mujoco_model",
                 "stewart.plants.divergence", "stewart.safety.states", "stewart.safety.events",
                 "stewart.safety.limits", "stewart.safety.monitors", "stewart.safety.stop",
                 "stewart.safety.validator", "stewart.safety.run", "stewart.safety.ticks",
                 "stewart.safety.supervisor", "stewart.safety.operator", "stewart.teleop",
                 "stewart.commands.teleop", "stewart.teleop_report", "stewart.sensors.sources",
                 "stewart.sensors.live", "stewart.runs", "stewart.memory",
                 "stewart.fault_specs", "stewart.sensors.device"):
        assert name in MODULES, name
    assert not any(m.endswith("__main__") for m in MODULES)


@pytest.mark.parametrize("module", MODULES)
def test_every_listed_name_resolves(module: str) -> None:
    mod = importlib.import_module(module)
    names = getattr(mod, "__all__", None)
    assert names, f"{module} has no __all__"
    assert len(set(names)) == len(names), f"{module}.__all__ lists a name twice"
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing, f"{module}.__all__ lists missing names {missing}"


def test_design_contract_names_exist() -> None:
    # docs/architecture.md: the stable kinematics/design surface
    for name in ("paper_design", "PlatformDesign", "RigidBody", "inverse_kinematics",
                 "inverse_jacobian", "forward_kinematics", "FKResult"):
        assert name in stewart.__all__ and hasattr(stewart, name)
    assert callable(stewart.PlatformDesign.from_points)


@pytest.mark.parametrize(("cls", "builtin"), [
    (errors.DesignError, ValueError), (errors.InputError, ValueError),
    (errors.UnreachablePoseError, ValueError), (errors.ConvergenceError, RuntimeError),
    (errors.SingularityError, RuntimeError), (errors.DependencyError, RuntimeError),
])
def test_errors_inherit_the_root_and_a_builtin(cls: type, builtin: type) -> None:
    assert issubclass(cls, errors.StewartError) and issubclass(cls, builtin)


def test_core_import_does_not_pull_matplotlib() -> None:
    import subprocess
    import sys

    code = ("import sys, stewart, stewart.workspace, stewart.kinematics; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip()
    assert out == "False"
