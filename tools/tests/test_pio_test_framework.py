"""The test-framework library PlatformIO adds to each environment's
lib_deps (it does so for every environment as soon as test/ holds a test_*
folder): GoogleTest from the version CMake builds with for native, nothing
for the board (PlatformIO's default, Unity, would be installed by
`pio run -e teensy31`). Read the way PlatformIO's TestRunnerFactory does,
from platformio.ini and test/test_custom_runner.py; the runner is made
without its constructor, which would install the env's platform."""

import importlib
import os
from pathlib import Path

import pytest
from platformio.compat import load_python_module
from platformio.project.config import ProjectConfig
from platformio.test.result import TestSuite as PioTestSuite
from platformio.test.runners.factory import TestRunnerFactory

ROOT = Path(__file__).resolve().parents[2]


def extra_lib_deps(env: str) -> list:
    config = ProjectConfig(str(ROOT / "platformio.ini"), parse_extra=False)
    framework = config.get(f"env:{env}", "test_framework")
    module_name = f"platformio.test.runners.{framework}"
    if framework == "custom":
        test_dir = ROOT / config.get("platformio", "test_dir")
        module = load_python_module(module_name, str(test_dir / "test_custom_runner.py"))
    else:
        module = importlib.import_module(module_name)
    runner_cls = getattr(module, TestRunnerFactory.get_clsname(framework))
    runner = runner_cls.__new__(runner_cls)
    runner.test_suite = PioTestSuite(env, "*")
    runner.project_config = config
    return list(runner.EXTRA_LIB_DEPS or [])


@pytest.fixture(autouse=True)
def in_project(monkeypatch):
    monkeypatch.chdir(ROOT)  # PlatformIO resolves the project's paths from the working directory
    yield
    os.environ.pop("GTEST_COLOR", None)


def test_native_gets_googletest_from_cmakes_version_on():
    assert extra_lib_deps("native") == ["google/googletest@^1.12.1"]


def test_the_board_build_gets_no_test_framework():
    assert extra_lib_deps("teensy31") == []
