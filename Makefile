# grains: the two commands of README.md are `make run` and `make test`.
BUILD ?= build
JOBS ?= $(shell nproc)
GENERATOR := $(shell command -v ninja >/dev/null 2>&1 && echo Ninja || echo "Unix Makefiles")

.PHONY: deps build test run bench figures figures-full clean

deps:
	@scripts/deps.sh

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -G "$(GENERATOR)" -DCMAKE_BUILD_TYPE=Release

build: deps $(BUILD)/CMakeCache.txt
	cmake --build $(BUILD) -j $(JOBS)

# The whole default test suite (unit, physics, regression); long validation
# runs are labelled `validation` and excluded here (see docs/testing.md).
test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS) -LE validation

# The built-in default job (README): prepare 1400 disks, then SRC to eps_2 = 0.03;
# outputs in results/default (an earlier default run there is replaced).
run: build
	$(BUILD)/bin/grains run

figures: build
	scripts/figures.sh

figures-full: build
	scripts/figures.sh --full

bench: build
	$(BUILD)/bin/grains bench --sample bench/data/dense_5600.txt --steps 20000 --threads 1

clean:
	rm -rf $(BUILD)
