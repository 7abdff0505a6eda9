# The commands of README.md. Those that build install the Debian packages they need first.
BUILD ?= build
JOBS ?= $(shell nproc)
SAMPLE ?= data/samples/astronaut.png

# make eval: the paper's Table I, figures and out/eval/index.html on data/eval/ (built by
# scripts/fetch-eval-images.sh). Exit status 3 from fusedep eval (a controller not available in
# this build, or a file skipped; each is reported) does not fail the target.
EVAL_WIDTH ?= 256
EVAL_CONTROLLERS ?= naive,delay,optimal,learned,sublayer,sublayer-superposed
# EVAL_FLAGS: --cmy-copies adds each image's CMY-mapped copy (docs/sublayer.md, "In eval").
EVAL_FLAGS ?= --cmy-copies
EVAL_IMAGES ?= data/eval
EVAL_OUT ?= out/eval
EVAL_RUN ?=

# make fuzz: every libFuzzer harness of fuzz/ (clang, ASan + UBSan, built in $(FUZZ_BUILD)) for
# FUZZ_SECONDS each, one after the other, from the seeds in fuzz/corpus/ (new inputs are kept in
# $(FUZZ_BUILD)/corpus/, crashes in $(FUZZ_BUILD)/artifacts/). make test ends with a smoke run of
# FUZZ_SMOKE_SECONDS per harness.
FUZZ_BUILD ?= build-fuzz
FUZZ_SECONDS ?= 300
FUZZ_SMOKE_SECONDS ?= 3
CCACHE := $(shell command -v ccache 2>/dev/null)

.PHONY: all deps build run test bench clean eval eval-learned regression-figures fuzz-build fuzz fuzz-smoke \
  format-check paint-demo score-demo

all: build

deps:
	@bash scripts/install-deps.sh

build: deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)

run: build
	$(BUILD)/fusedep print $(SAMPLE) -o out/astronaut
	@echo "Look at out/astronaut/: target.png (gamut-mapped target), print.png (simulated print),"
	@echo "metrics.json (PSNR, SSIM, DeltaE), feedrates.csv and print.gcode (for the printer)."

# make paint-demo: slices the bundled demo vase with PrusaSlicer and paints it with colour bands
# along Z (README, "Painting a sliced object"); outputs in out/paint-demo/.
PAINT_COLORS ?= \#e02020,\#f0d020,\#2040e0,\#20a040,\#e02020
PAINT_COLOR ?= gradient:z:$(PAINT_COLORS)
paint-demo: build
	@mkdir -p out/paint-demo
	prusa-slicer --export-gcode --load data/slicer/prusa-0.4mm.ini \
	  --output out/paint-demo/demo-vase.gcode data/models/demo-vase.stl
	$(BUILD)/fusedep paint out/paint-demo/demo-vase.gcode --color '$(PAINT_COLOR)' \
	  -o out/paint-demo --planner optimal --compare delay,naive
	@echo "Look at out/paint-demo/: preview.png, layers.svg, metrics.json; painted.gcode is for the printer."

# make score-demo: what per-layer mixing scripts of the kind slicers ship deposit on the demo vase
# against paint-demo's gradient, beside what paint's own file deposits (docs/score.md): a blend
# between the gradient's colours (their inverse mixtures, from fusedep print --controller naive
# of a strip of them) and a script with each layer's own colour; outputs in out/score-demo/.
SCORE_OUT ?= out/score-demo
score-demo: paint-demo
	@mkdir -p $(SCORE_OUT)
	$(PYTHON) tests/support/gradient_strip.py '$(PAINT_COLORS)' 5 $(SCORE_OUT)/stops.ppm
	$(BUILD)/fusedep print $(SCORE_OUT)/stops.ppm --controller naive -o $(SCORE_OUT)/stops
	$(PYTHON) tests/support/per_layer_blend.py out/paint-demo/demo-vase.gcode \
	  $(SCORE_OUT)/blend.gcode --stops-csv $(SCORE_OUT)/stops/feedrates.csv
	$(PYTHON) tests/support/gradient_strip.py '$(PAINT_COLORS)' \
	  $$(grep -c '^;LAYER_CHANGE' out/paint-demo/demo-vase.gcode) $(SCORE_OUT)/layers.ppm
	$(BUILD)/fusedep print $(SCORE_OUT)/layers.ppm --controller naive -o $(SCORE_OUT)/layers
	$(PYTHON) tests/support/per_layer_blend.py out/paint-demo/demo-vase.gcode \
	  $(SCORE_OUT)/per-layer.gcode --stops-csv $(SCORE_OUT)/layers/feedrates.csv
	$(BUILD)/fusedep score $(SCORE_OUT)/blend.gcode --color '$(PAINT_COLOR)' -o $(SCORE_OUT)/blend
	$(BUILD)/fusedep score $(SCORE_OUT)/per-layer.gcode --color '$(PAINT_COLOR)' \
	  -o $(SCORE_OUT)/per-layer
	$(BUILD)/fusedep score out/paint-demo/painted.gcode --color '$(PAINT_COLOR)' \
	  -o $(SCORE_OUT)/paint
	@echo "Compare $(SCORE_OUT)/{blend,per-layer,paint}/metrics.json and preview.png."

test: build fuzz-build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
	@bash scripts/fuzz.sh $(FUZZ_BUILD) $(FUZZ_SMOKE_SECONDS)

fuzz-build: deps
	@CC=clang CXX=clang++ cmake -S . -B $(FUZZ_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DFUSEDEP_FUZZ=ON -DFUSEDEP_LEARN=OFF -DFUSEDEP_TESTS=OFF -DFUSEDEP_BENCH=OFF -DFUSEDEP_WERROR=OFF \
	  $(if $(CCACHE),-DCMAKE_CXX_COMPILER_LAUNCHER=$(CCACHE)) >/dev/null
	@cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzzers

fuzz: fuzz-build
	@bash scripts/fuzz.sh $(FUZZ_BUILD) $(FUZZ_SECONDS)

fuzz-smoke: fuzz-build
	@bash scripts/fuzz.sh $(FUZZ_BUILD) $(FUZZ_SMOKE_SECONDS)

# make format-check: fails when a tracked C++ file drifts from .clang-format (.ci/run runs it).
format-check: deps
	@git ls-files '*.cpp' '*.h' | xargs clang-format --dry-run --Werror
	@echo "format-check: every tracked C++ file follows .clang-format"

bench: build
	@for b in $(BUILD)/bench_*; do echo "== $$b"; $$b; done

# make eval-learned: learned vs delay vs optimal on data/eval and held-out procedural images at
# 64, 256 and 512 px, and on the nozzle grid (scripts/eval-learned.sh; out/eval-learned/summary.md).
eval-learned: build
	@bash scripts/eval-learned.sh $(BUILD) out/eval-learned

eval: build
	@bash scripts/fetch-eval-images.sh $(EVAL_IMAGES)
	@status=0; $(BUILD)/fusedep eval --images $(EVAL_IMAGES) --controllers $(EVAL_CONTROLLERS) \
	  --width $(EVAL_WIDTH) -o $(EVAL_OUT) $(EVAL_FLAGS) $(if $(EVAL_RUN),--run $(EVAL_RUN)) || status=$$?; \
	if [ $$status -eq 3 ]; then echo "make eval: some of it was left out (reported above)"; \
	elif [ $$status -ne 0 ]; then exit $$status; fi
	@echo "Open $(EVAL_OUT)/index.html: the table, per-image strips with zoomed insets, error maps."

# make regression-figures: re-pins every planner's figures on the procedural images, the sublayer
# block and the shipped policy's validation figures (tests/data/regression/; docs/gcode.md).
# ONLY=planners|sublayer|validation regenerates one block.
PYTHON ?= /usr/bin/python3
ONLY ?=
regression-figures: build
	$(PYTHON) scripts/make-regression-figures.py --fusedep $(BUILD)/fusedep $(if $(ONLY),--only $(ONLY))

clean:
	rm -rf $(BUILD) $(FUZZ_BUILD)
