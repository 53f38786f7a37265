# PlatformIO pre-script: keeps nanopb 0.4.7's build hook from running pip on
# every build.
#
# The hook (Nanopb's generator/platformio_generator.py, run for every build
# that has Nanopb in lib_deps) tests for Google's protobuf runtime with
# `import protobuf`. No module has that name (the runtime is
# `google.protobuf`; nanopb 0.4.8 corrected the test), so the test always
# fails and the hook runs `pip install protobuf>=3.19.1` each time, which
# needs the network and can change PlatformIO's Python under the build.
# When the runtime is installed in PlatformIO's Python (tools/setup.sh pins it
# in .venv; a first plain `pio run` gets it through the hook), this registers
# it under the name the hook imports, so the hook finds it and installs
# nothing. Without it, the hook installs it as before, once: the next build
# finds it here. (grpcio-tools, the hook's other test, is named correctly.)
import sys

try:
    import google.protobuf
except ImportError:
    pass
else:
    sys.modules.setdefault("protobuf", google.protobuf)
