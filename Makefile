# Entry points. `make test` is the README's test command and what CI runs.
#   make test    install what is missing, build, run every test
#   make demo    the main job: simulated sculpture running exp2, figures
#   make bench   benchmarks, one `name=value unit` per line
#   make target  Cortex-M4 image under QEMU, on-target figures
#   make fuzz    bounded libFuzzer run over the bus receive path
#   make lint    cppcheck + clang-tidy (firmware), ruff + mypy (host), clang-format +
#                ruff format (all C++ and Python), generated wire tables vs proto/
BUILD     ?= build/native
DEMO_BUILD ?= build/demo
ARM_BUILD ?= build/arm
FUZZ_SECONDS ?= 60
JOBS ?= $(shell nproc)

.PHONY: all setup build test demo bench target fuzz lint clean

all: build

setup:
	@bash tools/setup.sh

build: setup
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)

lint: setup
	@bash tools/lint.sh

test: setup
	@bash tools/test_all.sh

bench: build
	@bash tools/bench.sh $(BUILD)

# Installs and builds only what the demo runs (tools/setup.sh --demo, cbla-sim
# in its own build folder).
demo:
	@bash tools/demo.sh $(DEMO_BUILD)

target: setup
	@bash tools/target.sh $(ARM_BUILD)

fuzz: setup
	@bash tools/fuzz.sh $(FUZZ_SECONDS)

clean:
	rm -rf build/native build/demo build/arm build/fuzz
