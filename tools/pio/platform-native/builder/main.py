# SCons builder of the project's stand-in `native` platform: PlatformIO's
# default tools (gcc, g++, ar from PATH) build the program; `exec` (and
# `upload`, as for the registry's platform) runs it. The test runner runs the
# program itself, so nothing else is needed for `pio test -e native`.
from SCons.Script import AlwaysBuild, Default, DefaultEnvironment

env = DefaultEnvironment()
program = env.BuildProgram()
run_program = env.VerboseAction("$SOURCE $PROGRAM_ARGS", "Running $SOURCE")
AlwaysBuild(env.Alias("exec", program, run_program))
AlwaysBuild(env.Alias("upload", program, run_program))
Default([program])
