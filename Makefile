# Two commands for a newcomer: `make demo` (the main job) and `make test` (the tests).
# Both bootstrap .venv with a Python >= 3.12 on first use.
# The main job: collect human demos -> prepare -> lerobot-train -> grid-eval on the Franka, the Kinova (row 2) and the UR5e.
# RUNS=runs/main and DEMO_FLAGS (e.g. --train-steps 2000 --resume) can be overridden.
# Name configurations in DEMO_FLAGS as A1-B1, not A1->B1 (the shell would read '>' as a redirect):
#   make demo DEMO_FLAGS="--franka-configurations A1-B1 A2-C2"

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
PYTEST_FLAGS ?=
RUNS    ?= runs/main
DEMO_FLAGS ?=

BASELINE ?= runs/baseline
# The visual baseline: configs/diffusion_baseline.json is the CPU setting (one camera, 2 observation
# steps; 2500 steps took 56 min on a 2-core AMD EPYC, docs/experiments.md); the thesis' setting on a GPU:
#   make baseline BASELINE_CONFIG=configs/diffusion_baseline_thesis.json BASELINE_STEPS=72500 BASELINE_DEVICE=cuda
BASELINE_CONFIG ?= configs/diffusion_baseline.json
BASELINE_STEPS ?= 2500
BASELINE_DEVICE ?= cpu
# one loader process decodes the next batch while the model trains on this one
BASELINE_LOADERS ?= 1
PRIVILEGED ?= runs/privileged
PRIVILEGED_STEPS ?= 2000
# the baseline subset (baseline.record.BASELINE_CONFIGURATIONS: A->B, A->C, B->C, both rows), as grid-eval reads it
PRIVILEGED_SUBSET := a1-b1 a1-c1 a1-b2 a1-c2 b1-c1 b1-c2 a2-b1 a2-c1 a2-b2 a2-c2 b2-c1 b2-c2

.PHONY: demo results demo-synthetic baseline baseline-privileged test lint test-slow bench bench-speed venv clean

$(STAMP): pyproject.toml
	@python_bin=$$(scripts/find_python.sh) || exit 1; \
	  echo "Creating $(VENV) with $$python_bin"; \
	  [ -x $(PY) ] || $$python_bin -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle main-job --output $(RUNS) $(DEMO_FLAGS)
	$(MAKE) results

# The current default's page: the reports of $(RUNS) (the main job and the experiments run into it)
# copied to docs/results/current, docs/results.md and the README's table made from them, each split
# beside the previous default's page (COMPARE; empty: no comparison).
COMPARE ?= docs/results/archive/speed
results: $(STAMP)
	$(VENV)/bin/lerobot-particle results --runs $(RUNS) --archive docs/results/current --output docs/results.md \
	  --readme README.md $(if $(COMPARE),--compare $(COMPARE))

# Thesis 5.4-5.5: robot demos -> LeRobot's diffusion policy -> both policies on the same splits
# (needs the main job's checkpoint in $(RUNS)).
baseline: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle record-robot-demos --output $(BASELINE)/demos --demos 50 --seed 0 --overwrite
	rm -rf $(BASELINE)/train
	OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 $(VENV)/bin/lerobot-train --config_path=$(BASELINE_CONFIG) \
	  --dataset.repo_id=local/pour_franka_visual --dataset.root=$(BASELINE)/demos --dataset.video_backend=pyav \
	  --policy.device=$(BASELINE_DEVICE) --num_workers=$(BASELINE_LOADERS) --policy.push_to_hub=false \
	  --steps=$(BASELINE_STEPS) --log_freq=50 \
	  --save_freq=500 --seed=0 --output_dir=$(BASELINE)/train --job_name=visual_baseline
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle baseline-eval --runs $(RUNS) \
	  --baseline $(BASELINE)/train/checkpoints/last/pretrained_model

# The privileged baseline: the same 50 robot demos, but the objects' true poses + the arm state as the
# only observations (no images) -> LeRobot's diffusion policy -> the baseline subset with the seeds of
# baseline-eval's "subset" split (report beside the particle policy's: $(RUNS)/visual_subset/privileged).
baseline-privileged: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle record-robot-demos --observation state \
	  --output $(PRIVILEGED)/demos --demos 50 --seed 0 --overwrite
	rm -rf $(PRIVILEGED)/train
	OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 $(VENV)/bin/lerobot-train --config_path=configs/diffusion_privileged.json \
	  --dataset.repo_id=local/pour_franka_state --dataset.root=$(PRIVILEGED)/demos \
	  --policy.device=cpu --num_workers=0 --policy.push_to_hub=false --steps=$(PRIVILEGED_STEPS) --log_freq=100 \
	  --save_freq=$(PRIVILEGED_STEPS) --seed=0 --output_dir=$(PRIVILEGED)/train --job_name=privileged_baseline
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle grid-eval \
	  --policy.path=$(PRIVILEGED)/train/checkpoints/last/pretrained_model --robot franka --protocol lifted --trials 2 --seed 0 \
	  --configurations $(PRIVILEGED_SUBSET) --output $(RUNS)/visual_subset/privileged

demo-synthetic: $(STAMP)
	$(VENV)/bin/lerobot-particle synthetic-demo

# The linter first (rules in pyproject.toml), then the fast tests, one worker per CPU (pytest-xdist;
# a test file stays on one worker, so its module fixtures are built once).
TEST_WORKERS ?= auto
test: lint
	$(PY) -m pytest -m "not slow" -n $(TEST_WORKERS) --dist loadfile $(PYTEST_FLAGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The slow tier: end-to-end runs the fast tests cover in smaller pieces (CI runs both).
test-slow: $(STAMP)
	$(PY) -m pytest -m slow -n $(TEST_WORKERS) --dist loadfile $(PYTEST_FLAGS)

bench: $(STAMP)
	$(PY) benchmarks/bench_planning.py
	$(PY) benchmarks/bench_policy.py --threads 1 --sizes cpu
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) benchmarks/bench_data.py

# Speed, before and after in one run on this machine (issue 35): the code of BEFORE beside this checkout's,
# into $(RUNS) (the results page's "Speed" section); BEFORE_POLICY: a checkpoint both codes load (one trained
# before prepared format 3), planned with this checkout's 2 denoising steps against the checkpoint's own.
BEFORE ?= 51311a8
BEFORE_POLICY ?= runs/pixel_tracker_main/train/checkpoints/last/pretrained_model
bench-speed: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) benchmarks/bench_closed_loop.py --policy.path $(BEFORE_POLICY) --before $(BEFORE) \
	  --after-overrides '{"num_inference_steps": 2}' --json $(RUNS)/bench_closed_loop.json
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) benchmarks/bench_plan_times.py --policy.path $(BEFORE_POLICY) --before $(BEFORE) \
	  --trials 4 --after-overrides '{"num_inference_steps": 2}' --json $(RUNS)/bench_plan_times.json
	$(PY) benchmarks/bench_train_step.py --raw $(RUNS)/raw --before $(BEFORE) --steps 240 --rounds 3 \
	  --json $(RUNS)/bench_train_step.json

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis *.egg-info
