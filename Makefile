# The two commands of README.md. Both install the Debian packages they need first.
BUILD ?= build
JOBS ?= $(shell nproc)
SAMPLE ?= data/samples/astronaut.png

.PHONY: all deps build run test bench clean

all: build

deps:
	@bash scripts/install-deps.sh

build: deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)

run: build
	$(BUILD)/fusedep print $(SAMPLE) -o out/astronaut --controller delay
	@echo "Look at out/astronaut/: target.png (gamut-mapped target), print.png (simulated print),"
	@echo "metrics.json (PSNR, SSIM, DeltaE), feedrates.csv and print.gcode (for the printer)."

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

bench: build
	@for b in $(BUILD)/bench_*; do echo "== $$b"; $$b; done

clean:
	rm -rf $(BUILD)
