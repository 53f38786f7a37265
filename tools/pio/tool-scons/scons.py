# PlatformIO runs `<tool-scons>/scons.py`; this package's SCons is PyPI's
# `scons`, installed into the same Python environment as PlatformIO.
import sys

from SCons.Script.Main import main

if __name__ == "__main__":
    sys.exit(main())
