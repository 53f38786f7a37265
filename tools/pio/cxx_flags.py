# PlatformIO pre-script: the environment's `custom_cxx_flags` go to the C++
# compiler only. build_flags reach C files too, and GCC warns about each
# C++-only flag given to its C compiler (-fno-rtti, -fno-threadsafe-statics).
# A pre-script's changes reach every library and the framework.
Import("env")  # noqa: F821 (SCons injects Import)

env.Append(CXXFLAGS=env.GetProjectOption("custom_cxx_flags", "").split())  # noqa: F821
