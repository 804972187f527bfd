# twddr-gen: the Makefile is the index. Every target that needs Python creates the
# virtual environment itself (.venv, exact versions from constraints.txt).
#
#   make demo             the main job: the three profiles' Section 7 runs (report), tuning reports, limits map, short
#                         robustness studies and the region of attraction -> out/
#   make test             the fast tier of the tests (the README's test command; about two minutes)
#   make test-all         every test: the fast tier and the slow one (CI runs it)
#   make test-no-avx512   the fast tier with NumPy's and OpenBLAS's AVX-512 kernels off (CI runs it)
#   make derive           regenerate generated/ from derive/ (SymPy), rebuild the C library
#   make check-generated  fail with a diff if generated/ differs from what derive writes
#   make lint             pyflakes over derive/, src/, tools/ and tests/ (generated/ is excluded)
#   make typecheck        mypy over src/twddr_gen (py.typed promises types) and tools/
#   make contract         the outside contract check (../shared/tools/check_contract.py)
#   make check-install    `pip install .` into a scratch venv; the model loads from another directory
#   make bench            benchmarks: simulation speed -> docs/bench/sim.json, docs/benchmarks.md
#   make bench-derive     benchmark: `make derive` from scratch -> docs/bench/derive.json
#   make bench-robust     benchmark: 1000 runs of 7.1 through the study's LocalCluster (and once in the Python loop)
#   make bench-tune       benchmark: the gain design (Table 1, a short robust design): wall times, where the time goes
#   make bench-commands   benchmark: make test, make test-all, make demo, the gain designs -> docs/bench/cmd_*.json
#   make check-bench      fail where docs/benchmarks.md or a quoted figure is not what docs/bench/*.json give
#   make figures          make demo, copy the manual's figures to docs/figures/, rewrite its measured tables
#   make docs             docs/CONFIGURATION.md from the setting declarations, then the manual (Sphinx, MyST):
#                         docs/*.md and the API reference -> docs/_build/html/; any warning fails it
#   make firmware         the C controller built as firmware would build it (C99, -Wall -Wextra -pedantic -Werror
#                         -Wdouble-promotion -Wconversion -Wshadow, double and float), a software-in-the-loop run,
#                         the replay of test vectors, injected faults, callgrind instruction counts, the stack per
#                         function, the Cortex-M4F cross-compile where arm-none-eabi-gcc is installed -> out/firmware/
#   make clean            remove the venv, build files and out/

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
export MPLBACKEND ?= Agg

.PHONY: test-all test-no-avx512 firmware demo-runs demo-tune-recommended docs venv derive check-generated check-install test lint typecheck contract bench bench-derive bench-robust bench-tune bench-commands check-bench demo figures clean

venv: $(STAMP)

$(STAMP): pyproject.toml setup.py constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[dev,mujoco,docs]'
	@touch $(STAMP)

# Regenerate generated/ and rebuild the compiled C model in place (editable install).
derive: $(STAMP)
	$(PY) -m derive
	$(PY) setup.py -q build_ext --inplace >/dev/null

check-generated: $(STAMP)
	@tmp=$$(mktemp -d); \
	$(PY) -m derive --out $$tmp >/dev/null || { rm -rf $$tmp; exit 1; }; \
	if diff -ru generated $$tmp -x __pycache__; then \
	  echo "check-generated: generated/ is up to date"; rm -rf $$tmp; \
	else \
	  echo "check-generated: generated/ differs from what derive/ writes (diff above); run: make derive"; \
	  rm -rf $$tmp; exit 1; \
	fi

check-install:
	@tmp=$$(mktemp -d); \
	$(PYTHON) -m venv $$tmp/venv && \
	$$tmp/venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt . && \
	cd / && $$tmp/venv/bin/python -c "import twddr_gen.model as m; \
	assert m.c_library() is not None, 'compiled C model missing'; \
	assert list(m.motor_system().input_labels)[:2] == ['V_L', 'V_R'], 'example motor robot missing'; \
	print('check-install: installed package loads the generated model (C fast path built), labels', \
	      list(m.linear_system().state_labels))"; \
	rc=$$?; rm -rf $$tmp; exit $$rc

# The fast tier on both cores (pytest-xdist), in a shuffled order (pytest-randomly; the seed is in
# the first lines: replay with --randomly-seed=N), with the line coverage of src/twddr_gen; at least 85 %.
TEST_COV := --cov=src/twddr_gen --cov-report=term:skip-covered --cov-fail-under=85
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadscope $(TEST_COV)

# Everything: the fast tier and the slow one (tests marked slow: the full robust designs, every run at
# full length, the derivation under a second hash seed).
test-all: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadscope --runslow

# The fast tier again with NumPy's AVX-512 kernels and OpenBLAS's AVX-512 kernels switched off: the
# suite must not depend on which SIMD kernels the CPU offers (the machines of this kind differ).
test-no-avx512: $(STAMP)
	NPY_DISABLE_CPU_FEATURES="$(NO_AVX512)" OPENBLAS_CORETYPE=Haswell $(PY) -m pytest -q -n 2 --dist loadscope $(TEST_COV)
# NumPy 2.4's dispatch targets with AVX-512 (X86_V4 is the AVX-512 baseline; `python -c "import numpy;
# numpy.show_config()"` lists them); NumPy warns at import if one of them is not a dispatch target.
NO_AVX512 := X86_V4 AVX512_ICL AVX512_SPR

lint: $(STAMP)
	$(PY) -m pyflakes derive src tools tests

typecheck: $(STAMP)
	$(PY) -m mypy

contract: $(STAMP)
	$(PY) ../shared/tools/check_contract.py

# Each bench saves its figures (docs/bench/*.json) and rewrites docs/benchmarks.md and the figures the README
# and the manual quote from them (tools/benchdata.py); `make check-bench` fails where a page is not what they give.
bench: $(STAMP)
	$(PY) -m tools.bench --save
	$(PY) -m tools.benchdata

bench-derive: $(STAMP)
	$(PY) -m tools.bench_derive --save
	$(PY) -m tools.benchdata

bench-robust: $(STAMP)
	$(PY) -m tools.bench_robust --save
	$(PY) -m tools.benchdata

bench-commands: $(STAMP)
	$(PY) -m tools.bench_commands --save
	$(PY) -m tools.benchdata

check-bench: $(STAMP)
	$(PY) -m tools.benchdata --check

bench-tune: $(STAMP)
	$(PY) -m tools.bench_tune --save

# A short study of each profile (20 runs per scenario, default uncertainty; for the recommended
# profile the scenarios that differ: 7.3c, 7.3d and 7.4cw are mirror images of 7.3a, 7.3b and
# 7.4ccw for this left-right symmetric robot) and the region of attraction first, so that
# out/metrics.md shows their rates beside the single runs; the runs with contacts (MuJoCo, --plant
# mujoco: all of the paper profile's, which fall at once, and those of the recommended and realistic
# profiles' that differ: about 20 s each), which out/metrics.md shows beside the rolling model's; then the three profiles side by
# side (out/paper, out/recommended, out/realistic: its Section 7 runs on the motor-driven robot it
# names, about 4 s; no study or design of it here, to keep demo near 3 minutes; out/metrics.md),
# the tuning reports (Table 1 vs designed; the recommended profile's design; its LQR beside its PIDs,
# out/tune-lqr, about 3 s) and the limits map. The recommended profile also runs with its LQR: a
# short study of 7.1, 7.3a and 7.5 (out/robust/recommended-lqr, 20 s under load) and Section 7 (out/recommended-lqr, by report),
# side by side with the cascade at the end of out/metrics.md.
demo: $(STAMP)
	@$(MAKE) --no-print-directory -j2 demo-runs demo-tune-recommended
	$(PY) -m twddr_gen.report --out out

# The two halves of demo, run side by side (-j2): a robust design of the recommended profile
# (about 100 s, one core) beside everything else. Only report rewrites out/ itself, so
# it runs after both.
demo-runs: $(STAMP)
	$(PY) -m twddr_gen.robust 7.1 7.2 7.3a 7.3b 7.4ccw 7.5 --runs 20 --profile recommended --out out/robust/recommended --quiet
	$(PY) -m twddr_gen.robust 7.1 7.3a 7.5 --runs 20 --profile recommended --controller lqr --out out/robust/recommended-lqr --quiet
	$(PY) -m twddr_gen.robust all --runs 20 --profile paper --out out/robust/paper --quiet
	$(PY) -m twddr_gen.robust roa --profile recommended --out out/robust/recommended --quiet
	$(PY) -m twddr_gen.simulate all --profile paper --plant mujoco --out out/mujoco/paper --quiet
	$(PY) -m twddr_gen.simulate 7.1 7.2 7.3a 7.3b 7.4ccw 7.5 --profile recommended --plant mujoco --out out/mujoco/recommended --quiet
	$(PY) -m twddr_gen.simulate 7.1 7.2 7.3a 7.3b 7.4ccw 7.5 --profile realistic --plant mujoco --out out/mujoco/realistic --quiet
	$(PY) -m twddr_gen.tune --out out/tune --quiet
	$(PY) -m twddr_gen.tune --method lqr --profile recommended --out out/tune-lqr --quiet
	$(PY) -m twddr_gen.simulate.limits_map --profile recommended --limits 2,5,10,20,40,80,160,none --out out/limits

# A shorter robust design than the one recommended.toml holds (no extra draws to start from, a pool
# of 8, 8 check draws: about 100 s; one process, as demo-runs has the other core);
# `python -m twddr_gen.tune --profile recommended` is the full one (about 3 minutes on two cores,
# 5 on one; tests/test_recommended.py checks the shipped gains are its result).
demo-tune-recommended: $(STAMP)
	$(PY) -m twddr_gen.tune --profile recommended --robust-samples 0 --pool-samples 8 --check-samples 8 --workers 1 --out out/tune-recommended

# The README's figures: a copy of a few of demo's plots (committed, docs/figures/).
FIGURES := paper/7.1.png paper/7.2.png recommended/7.1.png recommended/7.2.png recommended/7.3b.png \
           recommended/7.4ccw.png recommended/7.5.png limits/limits_map.png tune/pitch_root_locus.png \
           tune/velocity_bode.png
figures: demo
	@mkdir -p docs/figures
	@for f in $(FIGURES); do cp out/$$f docs/figures/$$(echo $$f | tr / _); done
	@echo "copied $(words $(FIGURES)) figures to docs/figures/"
	$(PY) -m tools.measured --readme docs/simulation.md

# The manual: docs/CONFIGURATION.md regenerated first (it is one of its pages), then the HTML build with
# every warning an error (-W; --keep-going lists them all): a broken link to a page or an anchor, a page
# in no toctree, an ambiguous cross-reference, a docstring that does not parse. -E reads every page each
# time: an incremental build would not repeat the warnings of the pages it did not reread.
docs: $(STAMP)
	$(PY) -m twddr_gen.config > docs/.CONFIGURATION.md.tmp && mv docs/.CONFIGURATION.md.tmp docs/CONFIGURATION.md
	$(PY) -m sphinx -W --keep-going -E -b html docs docs/_build/html

clean:
	rm -rf $(VENV) build src/*.egg-info src/twddr_gen/*.so out .pytest_cache docs/_build

# The C controller (src/twddr_gen/csrc/twddr_control.[ch]) as a firmware build would compile it, for double and
# for float (-DTWDDR_FLOAT), every compile line echoed, with -Wdouble-promotion -Wconversion -Wshadow besides the
# strict flags; its configuration and test vectors from the profile (python -m twddr_gen.firmware: the cascade's,
# the LQR's, the estimators'; the float build reads the float configuration, out/firmware/float/twddr_config.h,
# whose literals are float); a software-in-the-loop program (the controller against the generated plant, 7.3a:
# the cascade, then the LQR) and the replay of the vectors in both builds (double to 1e-9, float to 1e-3 of each
# column's largest value); the injected faults (csrc/firmware/twddr_faults.c: NaN and inf in each IMU channel, a
# stuck gyro, a saturated accelerometer, dt = 0, a delay out of range, 16-bit encoder counters that wrap; one line
# each and `faults: N of N handled`); callgrind's instructions per control step of the cascade, the LQR (each with
# the planner, alone and with the plant) and the Kalman filter's sample (the difference of two run lengths, so
# start-up cancels) where valgrind is installed; the stack of each controller function (gcc -fstack-usage); and,
# where arm-none-eabi-gcc is installed, the float library cross-compiled for a Cortex-M4F (-Os, hard float): its
# code size, its stack per function, and a failure if it references a double-precision helper (__aeabi_d*).
FW := out/firmware
CSRC := src/twddr_gen/csrc
FWFLAGS := -std=c99 -Wall -Wextra -pedantic -Werror -Wdouble-promotion -Wconversion -Wshadow -O2
M4FLAGS := -std=c99 -Wall -Wextra -pedantic -Werror -Wdouble-promotion -Wconversion -Wshadow -mcpu=cortex-m4 \
           -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os -ffunction-sections -fdata-sections -DTWDDR_FLOAT
firmware: $(STAMP)
	$(PY) -m twddr_gen.firmware --out $(FW)
	$(PY) -m twddr_gen.firmware --out $(FW)/float --precision float --header-only
	gcc $(FWFLAGS) -fstack-usage -I$(CSRC) -c $(CSRC)/twddr_control.c -o $(FW)/twddr_control.o
	gcc $(FWFLAGS) -DTWDDR_FLOAT -fstack-usage -I$(CSRC) -c $(CSRC)/twddr_control.c -o $(FW)/twddr_control_float.o
	gcc $(FWFLAGS) -I$(CSRC) -I$(FW) -Igenerated $(CSRC)/firmware/twddr_sil.c $(CSRC)/twddr_control.c generated/twddr_model.c -lm -o $(FW)/twddr_sil
	gcc $(FWFLAGS) -DTWDDR_FLOAT -I$(CSRC) -I$(FW)/float -Igenerated $(CSRC)/firmware/twddr_sil.c $(CSRC)/twddr_control.c generated/twddr_model.c -lm -o $(FW)/twddr_sil_float
	gcc $(FWFLAGS) -I$(CSRC) -I$(FW) $(CSRC)/firmware/twddr_replay.c $(CSRC)/twddr_control.c -lm -o $(FW)/twddr_replay
	gcc $(FWFLAGS) -DTWDDR_FLOAT -I$(CSRC) -I$(FW)/float $(CSRC)/firmware/twddr_replay.c $(CSRC)/twddr_control.c -lm -o $(FW)/twddr_replay_float
	gcc $(FWFLAGS) -I$(CSRC) -I$(FW) -Igenerated $(CSRC)/firmware/twddr_faults.c $(CSRC)/twddr_control.c generated/twddr_model.c -lm -o $(FW)/twddr_faults
	gcc $(FWFLAGS) -DTWDDR_FLOAT -I$(CSRC) -I$(FW)/float -Igenerated $(CSRC)/firmware/twddr_faults.c $(CSRC)/twddr_control.c generated/twddr_model.c -lm -o $(FW)/twddr_faults_float
	$(FW)/twddr_sil
	$(FW)/twddr_sil_float
	$(FW)/twddr_sil 20000 lqr-loop
	$(FW)/twddr_sil_float 20000 lqr-loop
	$(FW)/twddr_replay $(FW)/vectors.txt 1e-9
	$(FW)/twddr_replay_float $(FW)/vectors.txt 1e-3
	$(FW)/twddr_replay $(FW)/vectors_lqr.txt 1e-9 lqr
	$(FW)/twddr_replay_float $(FW)/vectors_lqr.txt 1e-3 lqr
	$(FW)/twddr_replay $(FW)/vectors_kalman.txt 1e-9 kalman
	$(FW)/twddr_replay_float $(FW)/vectors_kalman.txt 1e-3 kalman
	$(FW)/twddr_faults
	$(FW)/twddr_faults_float
	@echo "stack per function [bytes] (gcc -fstack-usage, double build):"; sed 's/^/  /' $(FW)/twddr_control.su
	@echo "stack per function [bytes] (float build):"; sed 's/^/  /' $(FW)/twddr_control_float.su
	@if command -v arm-none-eabi-gcc >/dev/null 2>&1; then \
	  echo "arm-none-eabi-gcc $(M4FLAGS) -fstack-usage -I$(CSRC) -c $(CSRC)/twddr_control.c -o $(FW)/twddr_control_m4f.o"; \
	  arm-none-eabi-gcc $(M4FLAGS) -fstack-usage -I$(CSRC) -c $(CSRC)/twddr_control.c -o $(FW)/twddr_control_m4f.o || exit 1; \
	  echo "Cortex-M4F float build, code size [bytes] (arm-none-eabi-size):"; arm-none-eabi-size $(FW)/twddr_control_m4f.o | sed 's/^/  /'; \
	  echo "Cortex-M4F float build, libm and libc functions it calls: $$(arm-none-eabi-nm -u $(FW)/twddr_control_m4f.o | awk '{print $$2}' | tr '\n' ' ')"; \
	  echo "stack per function [bytes] (Cortex-M4F float build, -Os; libm's own frames not included):"; sed 's/^/  /' $(FW)/twddr_control_m4f.su; \
	  if arm-none-eabi-nm -u $(FW)/twddr_control_m4f.o | grep -q '__aeabi_[dl]'; then \
	    echo "Cortex-M4F float build references double-precision or 64-bit helpers:"; arm-none-eabi-nm -u $(FW)/twddr_control_m4f.o | grep '__aeabi_[dl]'; exit 1; \
	  else echo "Cortex-M4F float build: no __aeabi_d* (double) or __aeabi_l* (64-bit) helper referenced"; fi; \
	  echo "arm-none-eabi-gcc $(M4FLAGS) -I$(CSRC) -nostartfiles -Wl,-e,twddr_planner_step --specs=nosys.specs $(CSRC)/twddr_control.c -lm -o $(FW)/twddr_control_m4f.elf"; \
	  arm-none-eabi-gcc $(M4FLAGS) -I$(CSRC) -nostartfiles -Wl,-e,twddr_planner_step --specs=nosys.specs $(CSRC)/twddr_control.c -lm -o $(FW)/twddr_control_m4f.elf || exit 1; \
	  echo "Cortex-M4F float build linked with newlib's libm (every library function kept), size [bytes]:"; arm-none-eabi-size $(FW)/twddr_control_m4f.elf | sed 's/^/  /'; \
	  if arm-none-eabi-nm $(FW)/twddr_control_m4f.elf | grep -q '__aeabi_[dl]'; then echo "the linked image holds __aeabi_d*/__aeabi_l* helpers"; exit 1; fi; \
	  echo "stack with libm [bytes] (worst chain from the linked image's prologues, python -m tools.m4_stack):"; \
	  $(PY) -m tools.m4_stack $(FW)/twddr_control_m4f.elf twddr_cascade_update twddr_planner_step twddr_estimator_update \
	    twddr_kalman_update twddr_lqr_update twddr_motor_command twddr_motor_command_lqr sinf cosf atan2f hypotf remainderf || exit 1; \
	else echo "arm-none-eabi-gcc is not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi); no Cortex-M4F build"; fi
	@if command -v valgrind >/dev/null 2>&1; then \
	  for build in twddr_sil twddr_sil_float; do for mode in controller loop lqr lqr-loop kalman; do \
	    for n in 1000 11000; do \
	      valgrind --tool=callgrind --callgrind-out-file=$(FW)/callgrind.$$build.$$mode.$$n $(FW)/$$build $$n $$mode >/dev/null 2>&1 || exit 1; \
	    done; \
	    a=$$(sed -n 's/^summary: //p' $(FW)/callgrind.$$build.$$mode.1000); b=$$(sed -n 's/^summary: //p' $(FW)/callgrind.$$build.$$mode.11000); \
	    echo "callgrind: $$build $$mode: $$(( (b - a) / 10000 )) instructions per control step"; \
	  done; done; \
	else echo "callgrind: valgrind is not installed; no instruction counts"; fi
