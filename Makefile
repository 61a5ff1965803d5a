# neuralpd: the README's two commands are `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONFIG ?= configs/rose.yaml

# The authors' real youBot logs: a folder holding `Experimental results`.
YOUBOT_LOGS ?= $(if $(wildcard ../shared/data/youbot-experiments/Experimental?results),../shared/data/youbot-experiments,)
export YOUBOT_LOGS

.PHONY: rl dynamics setup lock run test test-fast test-bench test-install lint typecheck docs results bench studies robustness paper figures table2 table3 table4 table5 table6 sim2real robot-logs clean-cache clean

setup: $(STAMP)

# Re-installs only when a pyproject.toml or the lock changes; the package is installed editable with
# every extra but rl (test brings all; docs the site's tools; rl's torch comes with make rl), and so is
# the example plugin package (examples/neuralpd-smc), whose entry points the plugin tests use.
# constraints.txt pins every package the results depend on (make lock refreshes it).
$(STAMP): pyproject.toml examples/neuralpd-smc/pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test,docs]" -e examples/neuralpd-smc
	touch $(STAMP)

# constraints.txt anew: the newest versions pyproject.toml allows, resolved in a fresh venv.
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet -e ".[test,docs]" -e examples/neuralpd-smc
	.lock-venv/bin/python -m pip freeze --exclude-editable | grep -vi '^neuralpd' > constraints.txt
	rm -rf .lock-venv

run: setup
	$(BIN)/neuralpd run $(CONFIG)

# On every core (pytest-xdist): the tests are safe side by side (each writes under its own tmp_path; Dask
# clusters are made per test, on free ports). worksteal: a worker that runs dry takes tests queued on the
# other (their lengths run from milliseconds to 30 s, so chunks handed out in advance leave one worker
# idle at the end); the expensive ones are queued first (tests/conftest.py).
test: setup
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m "not install and not bench"

# The install check (CI runs it after make test): `pip install .` into a fresh venv from the registry,
# the wheel's files and an experiment on the base install, some 100 s of pip alone.
test-install: setup
	$(BIN)/python -m pytest -q -m install

# The fast tier, for the edit-test loop: the unit tests but the expensive ones (marked `expensive`: every
# test in tests/e2e and tests/guarantees, and any test of a second or more; docs/design/testing.md).
test-fast: setup
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m "not expensive and not install and not bench"

# Each benchmark script at smoke sizes (BENCH_SMOKE=1; tests/benchmarks): that make bench still runs, not
# its figures. CI runs it after make test.
test-bench: setup
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m bench

# ruff (lint and format, the rules in pyproject.toml) over the package, tests, examples, benchmarks and docs;
# CI runs it. make typecheck: mypy over the typed core ([tool.mypy] files), in CI too.
lint: setup
	$(BIN)/ruff check neuralpd neuralpd_cli tests examples benchmarks docs
	$(BIN)/ruff format --check neuralpd neuralpd_cli tests examples benchmarks docs

typecheck: setup
	$(BIN)/mypy

# The documentation site (mkdocs-material; mkdocs.yml) into site/, strictly: a broken link, a missing page
# or reference fails it. `.venv/bin/mkdocs serve` serves it while you edit. make results: the results
# pages (docs/results/) and the README's headline, from the outputs of make paper, sim2real, studies,
# robustness, dynamics, rl and bench under runs/.
docs: setup
	DISABLE_MKDOCS_2_WARNING=true NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict
	@echo "file://$(CURDIR)/site/index.html"

results: setup
	$(BIN)/python docs/results/make_pages.py runs

# Each script prints its figures and keeps them as JSON in runs/bench/ (the results pages read it).
bench: setup
	$(BIN)/python benchmarks/bench_loop.py
	$(BIN)/python benchmarks/bench_gym.py
	$(BIN)/python benchmarks/bench_dynamics.py
	$(BIN)/python benchmarks/bench_memory.py
	$(BIN)/python benchmarks/bench_studies.py
	$(BIN)/python benchmarks/bench_sim2real.py
	$(BIN)/python benchmarks/bench_overheads.py
	$(BIN)/python benchmarks/bench_rl.py

# SNPD against two PIDs under the three conditions of Table 6, in simulation, on the sinusoid: the paper's
# PID (pid-paper) and the PID with velocity feedforward tuned by the study itself (pid-ff:
# configs/tune/pid-ff-robustness.yaml, 100 trials on the circle, each scored by the worst of the three
# conditions), 20 seeds each, then a comparison report (runs/robustness/report).
ROB := runs/robustness
CONDITIONS := ideal floor load
FLOOR := {kind: floor, std: [0.02, 0.02, 0.05], tau: 0.2}
LOAD := {kind: actuator, tau: 0.05, gain: [1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8]}
DISTURBANCE_ideal := []
DISTURBANCE_floor := [$(FLOOR)]
DISTURBANCE_load := [$(FLOOR), $(LOAD)]
robustness: setup
	rm -rf $(ROB)
	$(BIN)/neuralpd tune configs/tune/pid-ff-robustness.yaml --trials 100 --confirm 0 --out $(ROB)/tune-pid-ff > /dev/null
	@for k in $(CONDITIONS); do \
	  $(BIN)/neuralpd run configs/robustness/snpd-$$k.yaml --seeds 20 --out $(ROB)/snpd-$$k > /dev/null || exit $$?; \
	  $(BIN)/neuralpd run configs/robustness/pid-$$k.yaml --seeds 20 --set name=pid-paper-$$k --out $(ROB)/pid-paper-$$k \
	    > /dev/null || exit $$?; \
	done
	$(foreach k,$(CONDITIONS),$(BIN)/neuralpd run $(ROB)/tune-pid-ff/best.yaml --seeds 20 --set 'trajectory={kind: sinusoid}' \
	  --set metrics.window=null --set output.mcap=true --set 'disturbance=$(DISTURBANCE_$(k))' --set name=pid-ff-$(k) \
	  --out $(ROB)/pid-ff-$(k) > /dev/null &&) true
	$(BIN)/neuralpd compare $(foreach k,$(CONDITIONS),$(ROB)/snpd-$(k) $(ROB)/pid-ff-$(k) $(ROB)/pid-paper-$(k)) --out $(ROB)/report

# Tuning studies: SNPD's EKF, the PID's gains and the strong baseline's, the PID with velocity
# feedforward, tuned on the circle (100 trials each) across the conditions they are judged under: the
# ideal plant, a 0.1 s actuator lag and, where YOUBOT_LOGS is set, the plant identified from the real
# youBot (identified first; `tune --condition real=plant.yaml`), a trial scored by the worst of them,
# measured after the start-up transient (metrics.window [5, 60] s: the start pose is some 10 cm off the
# path) and each confirmed on 20 fresh seeds; then all checked on the rose (held out, 20 seeds, paired)
# against the paper's settings, and the tuned three again under the lag and the identified plant:
# runs/studies/report and runs/studies/robustness (stats.csv; the sentences, the ranking across
# conditions, in comparison.md). The primary measure is RMS on every axis.
STUDY := runs/studies
# a run that diverges (exit 3) is an answer the comparison reports; any other failure stops the campaign
OR_DIVERGED := || [ $$? -eq 3 ]
WINDOW := --set 'metrics.window=[5, 60]'
ROSE := --set trajectory.kind=rose --set output.mcap=false --seeds 20
LAG := --set 'disturbance=[{kind: actuator, tau: 0.1}]'
REAL := $(if $(YOUBOT_LOGS),--condition real=$(STUDY)/identified/plant.yaml)
studies: setup
	rm -rf $(STUDY)
	@if [ -n "$(YOUBOT_LOGS)" ]; then \
	  $(BIN)/neuralpd identify "$(YOUBOT_LOGS)/Experimental results" --no-figures --out $(STUDY)/identified > /dev/null; \
	fi
	$(BIN)/neuralpd tune configs/tune/snpd-ekf-circle.yaml --trials 100 $(REAL) --out $(STUDY)/tune-snpd-ekf
	$(BIN)/neuralpd tune configs/tune/pid-circle.yaml --trials 100 $(REAL) --out $(STUDY)/tune-pid
	$(BIN)/neuralpd tune configs/tune/pid-ff-circle.yaml --trials 100 $(REAL) --out $(STUDY)/tune-pid-ff
	$(BIN)/neuralpd run $(STUDY)/tune-snpd-ekf/best.yaml $(ROSE) --set name=rose-snpd-tuned --out $(STUDY)/rose-snpd-tuned > /dev/null
	$(BIN)/neuralpd run configs/paper/table3-snpd.yaml $(WINDOW) $(ROSE) --set name=rose-snpd-paper --out $(STUDY)/rose-snpd-paper > /dev/null
	$(BIN)/neuralpd run $(STUDY)/tune-pid/best.yaml $(ROSE) --set name=rose-pid-tuned --out $(STUDY)/rose-pid-tuned > /dev/null
	$(BIN)/neuralpd run configs/paper/table3-pid.yaml $(WINDOW) $(ROSE) --set name=rose-pid-paper --out $(STUDY)/rose-pid-paper > /dev/null
	$(BIN)/neuralpd run $(STUDY)/tune-pid-ff/best.yaml $(ROSE) --set name=rose-pid-ff-tuned --out $(STUDY)/rose-pid-ff-tuned > /dev/null
	$(BIN)/neuralpd compare $(STUDY)/rose-snpd-paper $(STUDY)/rose-snpd-tuned $(STUDY)/rose-pid-paper $(STUDY)/rose-pid-tuned \
	  $(STUDY)/rose-pid-ff-tuned --out $(STUDY)/report
	$(BIN)/neuralpd run $(STUDY)/tune-snpd-ekf/best.yaml $(ROSE) $(LAG) --set name=lag-snpd-tuned --out $(STUDY)/lag-snpd-tuned > /dev/null $(OR_DIVERGED)
	$(BIN)/neuralpd run $(STUDY)/tune-pid/best.yaml $(ROSE) $(LAG) --set name=lag-pid-tuned --out $(STUDY)/lag-pid-tuned > /dev/null $(OR_DIVERGED)
	$(BIN)/neuralpd run $(STUDY)/tune-pid-ff/best.yaml $(ROSE) $(LAG) --set name=lag-pid-ff-tuned --out $(STUDY)/lag-pid-ff-tuned > /dev/null $(OR_DIVERGED)
	@if [ -n "$(YOUBOT_LOGS)" ]; then \
	  real=$$($(BIN)/python -c "import sys, yaml; print(yaml.safe_dump(yaml.safe_load(open(sys.argv[1]))['disturbance'], default_flow_style=True, width=10**6).strip())" $(STUDY)/identified/plant.yaml) && \
	  { $(BIN)/neuralpd run $(STUDY)/tune-snpd-ekf/best.yaml $(ROSE) --set "disturbance=$$real" --set name=real-snpd-tuned --out $(STUDY)/real-snpd-tuned > /dev/null $(OR_DIVERGED); } && \
	  { $(BIN)/neuralpd run $(STUDY)/tune-pid/best.yaml $(ROSE) --set "disturbance=$$real" --set name=real-pid-tuned --out $(STUDY)/real-pid-tuned > /dev/null $(OR_DIVERGED); } && \
	  { $(BIN)/neuralpd run $(STUDY)/tune-pid-ff/best.yaml $(ROSE) --set "disturbance=$$real" --set name=real-pid-ff-tuned --out $(STUDY)/real-pid-ff-tuned > /dev/null $(OR_DIVERGED); }; \
	fi
	@# the real-* runs exist only once the recipe has made them: listed by the shell then, not by make's
	@# $$(wildcard), which is expanded before the recipe's first line runs
	$(BIN)/neuralpd compare $(STUDY)/rose-snpd-tuned $(STUDY)/rose-pid-tuned $(STUDY)/rose-pid-ff-tuned \
	  $(STUDY)/lag-snpd-tuned $(STUDY)/lag-pid-tuned $(STUDY)/lag-pid-ff-tuned \
	  $$(ls -d $(STUDY)/real-snpd-tuned $(STUDY)/real-pid-tuned $(STUDY)/real-pid-ff-tuned 2>/dev/null) --out $(STUDY)/robustness

# What learning adds to SNPD (examples/rl/study.py): PPO from scratch and PPO residuals on SNPD and on the
# PID with feedforward (its gains tuned by the study on the rose under the same plant,
# configs/tune/pid-ff-rl.yaml), 3 training seeds each, trained on the rose under the identified real-youBot plant
# where the authors' logs are (else the ideal plant), evaluated beside SNPD, the PID with feedforward and
# the paper's PID on the rose and held-out trajectories, into runs/rl/report. Installs the rl extra
# (stable-baselines3, torch's CPU build from PyTorch's index) with constraints-rl.txt's pins; make test
# never needs it. RL_STEPS: env-steps per training.
RL := runs/rl
RL_STEPS ?= 500000
TORCH_CPU := https://download.pytorch.org/whl/cpu
rl: setup
	$(BIN)/python -m pip install --quiet --extra-index-url $(TORCH_CPU) -c constraints.txt -c constraints-rl.txt -e ".[rl]"
	rm -rf $(RL)
	@plant=; condition=; \
	if [ -n "$(YOUBOT_LOGS)" ]; then \
	  $(BIN)/neuralpd identify "$(YOUBOT_LOGS)/Experimental results" --no-figures --out $(RL)/identified > /dev/null || exit 1; \
	  plant="--plant $(RL)/identified/plant.yaml"; condition="--condition real=$(RL)/identified/plant.yaml"; \
	fi; \
	$(BIN)/neuralpd tune configs/tune/pid-ff-rl.yaml --trials 100 --confirm 0 $$condition --out $(RL)/tune-pid-ff > /dev/null || exit 1; \
	$(BIN)/python examples/rl/study.py --out $(RL) $$plant --env-steps $(RL_STEPS) --pid-ff $(RL)/tune-pid-ff/best.yaml

# SNPD against two PIDs on the rose under the dynamics plant (MuJoCo, gravity, the default servos, the
# youBot's rated torque limits) with a payload of 0, 0.25, 0.5, 0.75 and 1.0 kg at the tool point
# (dynamics.payload.at: tool): the paper's PID (pid-paper) and the PID with velocity feedforward tuned by
# the study itself under this plant (pid-ff: configs/tune/pid-ff-dynamics.yaml, on the circle, the worse
# of no payload and 1 kg), 20 paired seeds each, metrics.window [5, 60], compared into runs/dynamics/report
# (against-dynamics-payload-mass.png: RMS and the time at the torque limit against the payload). A run
# that diverges (exit 3: an arm that falls) is an answer: the comparison says so.
DYN := runs/dynamics
PAYLOADS := 0 0.25 0.5 0.75 1.0
dynamics: setup
	rm -rf $(DYN)
	$(BIN)/neuralpd tune configs/tune/pid-ff-dynamics.yaml --trials 100 --confirm 0 --out $(DYN)/tune-pid-ff > /dev/null
	for mass in $(PAYLOADS); do \
	  dyn="dynamics={kind: mujoco, payload: {mass: $$mass, at: tool}}"; \
	  $(BIN)/neuralpd run configs/rose.yaml $(WINDOW) $(ROSE) --set "$$dyn" --set 'controller={kind: snpd}' \
	    --set name=rose-snpd-$${mass}kg --out $(DYN)/rose-snpd-$${mass}kg > /dev/null || [ $$? -eq 3 ] || exit 1; \
	  $(BIN)/neuralpd run configs/rose.yaml $(WINDOW) $(ROSE) --set "$$dyn" --set name=rose-pid-paper-$${mass}kg \
	    --out $(DYN)/rose-pid-paper-$${mass}kg > /dev/null || [ $$? -eq 3 ] || exit 1; \
	  $(BIN)/neuralpd run $(DYN)/tune-pid-ff/best.yaml $(ROSE) --set "$$dyn" --set name=rose-pid-ff-$${mass}kg \
	    --out $(DYN)/rose-pid-ff-$${mass}kg > /dev/null || [ $$? -eq 3 ] || exit 1; \
	done
	$(BIN)/neuralpd compare $(foreach m,$(PAYLOADS),$(DYN)/rose-snpd-$(m)kg $(DYN)/rose-pid-ff-$(m)kg $(DYN)/rose-pid-paper-$(m)kg) \
	  --out $(DYN)/report

# The paper's Tables 2-6 and Figures 7-16 into runs/paper (report.md, report.html beside them).
paper: setup robot-logs
	$(BIN)/neuralpd paper --out runs/paper

figures: setup robot-logs
	$(BIN)/neuralpd paper --out runs/paper --only figures

table2 table3: setup
	$(BIN)/neuralpd paper --out runs/paper --only $@

table4 table5 table6: setup robot-logs
	$(BIN)/neuralpd paper --out runs/paper --only $@

# Sim-to-real: every real run replayed under the ideal plant and under a plant identified on the other
# runs (leave one run out), SNPD over 20 seeds, PID with its recovered gains: runs/sim2real/report.md.
sim2real: setup robot-logs
	$(BIN)/neuralpd sim2real --logs "$(YOUBOT_LOGS)" --out runs/sim2real

robot-logs:
	@test -n "$(YOUBOT_LOGS)" -a -d "$(YOUBOT_LOGS)/Experimental results" || { \
	  echo "YOUBOT_LOGS: set it to a folder holding 'Experimental results': clone the authors' GitHub repository JesusHernandezBarragan/Adaptive-neural-PD-controllers-for-mobile-manipulator-trajectory-tracking"; exit 2; }

# numba's compiled closed loop, keyed on a hash of the source (neuralpd/core/numba_cache.py)
clean-cache:
	rm -rf $${XDG_CACHE_HOME:-$$HOME/.cache}/neuralpd

clean: clean-cache
	rm -rf $(VENV) .pytest_cache *.egg-info
