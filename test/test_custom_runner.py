"""The project's PlatformIO test runner: PlatformIO's GoogleTest runner with
one change, the test-framework library each environment needs.

  native    GoogleTest from 1.12.1 on, the version the CMake build uses
            (Debian's libgtest-dev); tools/pio.sh supplies exactly that one
            where the PlatformIO registry cannot be reached.
  others    none: the board build (`pio run -e teensy31`) has no suites, and
            with PlatformIO's default (Unity) it would install Unity all the
            same, because any folder test_* under test/ makes PlatformIO add
            the environment's test framework to its libraries.
"""

from platformio.test.runners.googletest import GoogletestTestRunner


class CustomTestRunner(GoogletestTestRunner):
    @property
    def EXTRA_LIB_DEPS(self):  # pylint: disable=invalid-name (PlatformIO's name)
        env = f"env:{self.test_suite.env_name}"
        if self.project_config.get(env, "platform") == "native":
            return ["google/googletest@^1.12.1"]
        return []
