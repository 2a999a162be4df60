# Everything installs itself: `make demo` and `make test` work on a fresh Debian machine.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa
STAMP := $(VENV)/.installed

.PHONY: paper-data models reproduce reproduce-fused setup demo test test-fast bench corner-states clean-data train-local train-global train-own train-all finetune finetune-local finetune-own finetune-scale finetune-scale-local finetune-scale-own train-scale train-scale-local train-scale-own train-scale-global train-scale-own-seed1 export-own-pair export-own-flip evaluate evaluate-30 bench-perception bench-controller plots dataset-size table3 bench-forests train-forest-edges train-hough-corner state-data train-corner-state train-corner-state-ensemble train-corner-locator grasp-aim lateral-accuracy state-heldout state-unseen

# The install (torch with its CUDA libraries, MuJoCo, OpenCV) takes about 6.5 GB in $(VENV); less free
# space than INSTALL_MIN_GB stops with a message instead of pip's "No space left on device" halfway.
INSTALL_MIN_GB ?= 8
$(STAMP): pyproject.toml constraints.txt
	@if [ ! -x $(PY) ]; then \
	  dir=$$(dirname $(VENV)); mkdir -p "$$dir"; \
	  free=$$(df -Pk "$$dir" | awk 'NR==2 {print int($$4 / 1048576)}'); \
	  if [ -n "$$free" ] && [ "$$free" -lt $(INSTALL_MIN_GB) ]; then \
	    echo "error: $$free GB free on the disk of $$(cd "$$dir" && pwd) (df -h), the .venv install needs about $(INSTALL_MIN_GB) GB;" \
	         "free some space (old clones, /tmp/pip-*), or set INSTALL_MIN_GB to install anyway"; exit 1; \
	  fi; \
	fi
	@if ! ldconfig -p | grep -q libOSMesa; then \
	  echo "installing Debian libosmesa6 (headless MuJoCo rendering)"; \
	  (apt-get update -qq && apt-get install -y -qq libosmesa6) || \
	  { echo "error: could not install libosmesa6 (need root and Debian's package mirror)"; exit 1; }; \
	fi
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip 2>/dev/null || true
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	@touch $(STAMP)

setup: $(STAMP)

# N whole minutes as Lightning's trainer.max_time (DD:HH:MM:SS, two-digit hours and minutes:
# 90 -> 00:01:30:00); anything but a whole number from 1 stops make with a message naming the variable.
minutes = $(if $(shell echo '$($(1))' | grep -Ex '0*[1-9][0-9]*'),$(shell printf '00:%02d:%02d:00' $$((10#$($(1)) / 60)) $$((10#$($(1)) % 60))),$(error $(1)=$($(1)): expected a whole number of minutes, at least 1))

# The main job on the embedded default, reduced in size so that it fits 20 minutes on 2 cores:
# a small training-towel dataset, the edge classifiers trained briefly (DEMO_MINUTES each, two
# at a time on one thread each: local beside global, then own beside the corner-state classifier
# and the corner locator, DEMO_STATE_SECONDS each), then evaluate.py on small test sets of cloths
# a-d (Table 3) and DEMO_ATTEMPTS closed-loop attempts per cloth with DEMO_METHODS of at most
# DEMO_MAX_STEPS actions each (the protocol: 30) (Tables 1-2), printed marked as reduced-size.
# DEMO_METHODS='[own,oracle]' adds the oracle (about 4 min more). The briefly trained models make
# long attempts, and the attempts are most of the demo's time.
DEMO_MINUTES ?= 2
DEMO_STATE_SECONDS ?= 60
DEMO_ATTEMPTS ?= 2
DEMO_METHODS ?= [own]
DEMO_MAX_STEPS ?= 20
DEMO = outputs/demo
DEMO_TRAIN = $(PY) train.py dataset_dir=data/demo_train data=small threads=1 trainer.max_epochs=1000 trainer.max_time=$(call minutes,DEMO_MINUTES) callbacks.progress.refresh_rate=50
DEMO_STATE_TIME = trainer.max_time=00:00:$(shell printf %02d:%02d $$(($(DEMO_STATE_SECONDS) / 60)) $$(($(DEMO_STATE_SECONDS) % 60)))
demo: $(STAMP)
	$(PY) -m clothsim.generate data=small workers=2 out=data/demo_train
	@echo "contact sheet: data/demo_train/contact_sheet.png"
	@mkdir -p $(DEMO)
	@echo "training the local and global detectors side by side for $(DEMO_MINUTES) min (logs: $(DEMO)-local.log, $(DEMO)-global.log)"
	$(DEMO_TRAIN) model=local_patch hydra.run.dir=$(DEMO)/local_patch > $(DEMO)-local.log 2>&1 & pa=$$!; \
	$(DEMO_TRAIN) model=global_fcn hydra.run.dir=$(DEMO)/global_fcn > $(DEMO)-global.log 2>&1 & pb=$$!; \
	wait $$pa && wait $$pb || { echo "demo training failed: see $(DEMO)-local.log, $(DEMO)-global.log"; exit 1; }
	@echo "training the own model beside the corner-state classifier and the corner locator (logs: $(DEMO)-edge_unet.log, $(DEMO)-corner_state.log, $(DEMO)-corner_locator.log)"
	$(DEMO_TRAIN) model=edge_unet hydra.run.dir=$(DEMO)/edge_unet > $(DEMO)-edge_unet.log 2>&1 & pa=$$!; \
	{ $(DEMO_TRAIN) model=corner_state $(DEMO_STATE_TIME) hydra.run.dir=$(DEMO)/corner_state > $(DEMO)-corner_state.log 2>&1 && \
	  $(DEMO_TRAIN) model=corner_locator $(DEMO_STATE_TIME) hydra.run.dir=$(DEMO)/corner_locator > $(DEMO)-corner_locator.log 2>&1; } & pb=$$!; \
	wait $$pa && wait $$pb || { echo "demo training failed: see $(DEMO)-edge_unet.log, $(DEMO)-corner_state.log, $(DEMO)-corner_locator.log"; exit 1; }
	$(PY) evaluate.py models.local=$(DEMO)/local_patch/model.onnx models.global=$(DEMO)/global_fcn/model.onnx \
	  models.own=$(DEMO)/edge_unet/model.onnx models.corner_state=$(DEMO)/corner_state/model.onnx models.corner_locator=$(DEMO)/corner_locator/model.onnx validation.dataset_dir=data/demo_train data.configurations=2 data.views=4 \
	  "test_dir='data/demo_test_{cloth}_s1000'" episodes.attempts=$(DEMO_ATTEMPTS) 'episodes.methods=$(DEMO_METHODS)' world.env.max_steps=$(DEMO_MAX_STEPS) \
	  episodes.reduced=true episodes.resume=false out=$(DEMO)/evaluate
	@echo "demo results: $(DEMO)/evaluate (table3.txt, tables12.txt, episodes_strip.png, unfolding_success.png)"

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

bench: $(STAMP)
	$(PY) benchmarks/generation.py

corner-states: $(STAMP)
	$(PY) benchmarks/corner_states.py --cloths train a b c d --n 500 --workers 2

# Edge classifiers (issue 3). Each model trains within TRAIN_MINUTES of CPU (TRAIN_THREADS torch
# threads) on data/paper_train_s0 (generated on first use, ~9 min on 2 cores), into outputs/runs/.
# The training towel's dataset, generated once before any recipe that reads it (so that `make -j2`
# never has two jobs generate it at once; a complete set is left as it is, in about 2 s).
paper-data: $(STAMP)
	$(PY) -m clothsim.generate data=paper workers=2 out=data/paper_train_s0

TRAIN_MINUTES ?= 35
TRAIN_THREADS ?= 2
# TRAIN_EPOCHS=N trains each edge model for N epochs instead of TRAIN_MINUTES of wall clock: the
# same model on a slower or faster machine (a wall budget gave 37 own-model epochs on one machine
# and 12 on another; "The models" in docs/measured.md lists the epochs each recipe reached)
TRAIN_EPOCHS ?=
TRAIN_BUDGET = $(if $(TRAIN_EPOCHS),trainer.max_epochs=$(TRAIN_EPOCHS) trainer.max_time=null,trainer.max_epochs=1000 trainer.max_time=$(call minutes,TRAIN_MINUTES))
TRAIN = $(PY) train.py threads=$(TRAIN_THREADS) $(TRAIN_BUDGET) callbacks.progress.refresh_rate=50

train-local: $(STAMP) paper-data
	$(TRAIN) model=local_patch hydra.run.dir=outputs/runs/local_patch

train-global: $(STAMP) paper-data
	$(TRAIN) model=global_fcn hydra.run.dir=outputs/runs/global_fcn

train-own: $(STAMP) paper-data
	$(TRAIN) model=edge_unet hydra.run.dir=outputs/runs/edge_unet

train-all: train-local train-global train-own

# A second stage from the best weights: lower learning rate, decayed on validation plateaus.
FINETUNE_MINUTES ?= 20
FINETUNE = $(PY) train.py threads=$(TRAIN_THREADS) trainer.max_epochs=1000 trainer.max_time=$(call minutes,FINETUNE_MINUTES) callbacks.progress.refresh_rate=50 'model.scheduler={name:plateau,factor:0.3,patience:2}'
best = $(firstword $(wildcard outputs/runs/$(1)/checkpoints/best-*.ckpt))

finetune-local: $(STAMP)
	$(FINETUNE) model=local_patch model.optimizer.lr=3e-4 init_from=$(call best,local_patch) hydra.run.dir=outputs/runs/local_patch_ft

finetune-own: $(STAMP)
	$(FINETUNE) model=edge_unet model.optimizer.lr=5e-4 init_from=$(call best,edge_unet) hydra.run.dir=outputs/runs/edge_unet_ft

finetune: finetune-local finetune-own

# A third stage: scale augmentation (crops / patches zoomed 0.6-1.25x, V_d re-run), from the
# fine-tuned weights. Cloths b and d are 0.6x the training towel, c is 1.2x.
SCALE = [0.6,1.25]
finetune-scale-local: $(STAMP)
	$(FINETUNE) model=local_patch model.optimizer.lr=3e-4 'datamodule.scale=$(SCALE)' init_from=$(call best,local_patch_ft) hydra.run.dir=outputs/runs/local_patch_scale

finetune-scale-own: $(STAMP)
	$(FINETUNE) model=edge_unet model.optimizer.lr=5e-4 'datamodule.scale=$(SCALE)' init_from=$(call best,edge_unet_ft) hydra.run.dir=outputs/runs/edge_unet_scale

finetune-scale: finetune-scale-local finetune-scale-own

# One stage instead of three (the current world's recipe): from scratch with scale augmentation,
# the depth relief scaled with the zoom (datamodule.relief) and the rate decayed on validation
# plateaus, into the same run folders as finetune-scale (evaluate / reproduce read those).
SCALE_TRAIN = $(TRAIN) 'datamodule.scale=$(SCALE)' datamodule.relief=true 'model.scheduler={name:plateau,factor:0.3,patience:2}'
train-scale-local: $(STAMP) paper-data
	$(SCALE_TRAIN) model=local_patch hydra.run.dir=outputs/runs/local_patch_scale

train-scale-own: $(STAMP) paper-data
	$(SCALE_TRAIN) model=edge_unet hydra.run.dir=outputs/runs/edge_unet_scale

# a second own model: the same recipe with another initialisation (seed=1; datamodule.seed=0 keeps
# the validation split and the training crops of edge_unet_scale)
train-scale-own-seed1: $(STAMP) paper-data
	$(SCALE_TRAIN) model=edge_unet seed=1 datamodule.seed=0 hydra.run.dir=outputs/runs/edge_unet_scale_seed1

# The own model that evaluate and reproduce read: one ONNX whose P(physical) is the mean of the two
# own-model runs' (outputs/runs/edge_unet_pair; chosen on the training towel's validation frames).
OWN_PAIR = edge_unet_scale edge_unet_scale_seed1
export-own-pair: $(STAMP)
	@for r in $(OWN_PAIR); do ls outputs/runs/$$r/checkpoints/best-*.ckpt >/dev/null 2>&1 || \
	  { echo "missing outputs/runs/$$r/checkpoints/best-*.ckpt: make train-scale-own train-scale-own-seed1 first"; exit 1; }; done
	$(PY) scripts/export_own_average.py $(foreach r,$(OWN_PAIR),$(call best,$(r))) --out outputs/runs/edge_unet_pair/model.onnx

# the own model read on the frame and on its mirror image, averaged (test-time flip; tried, not
# adopted) as one ONNX model (outputs/runs/edge_unet_flip/model.onnx; evaluate with models.own=<it>)
export-own-flip: $(STAMP)
	$(PY) scripts/export_own_average.py $(call best,edge_unet_scale) --flip --out outputs/runs/edge_unet_flip/model.onnx

# the global FCN with the same recipe, into global_fcn (the run evaluate.py reads)
train-scale-global: $(STAMP) paper-data
	$(SCALE_TRAIN) model=global_fcn hydra.run.dir=outputs/runs/global_fcn

train-scale: train-scale-local train-scale-own train-scale-own-seed1 train-scale-global
	$(MAKE) export-own-pair

# Seed 003 Table 3 on cloths a-d (test frames generated on first use) + accuracy vs beta.
# (configs/models/runs.yaml names make models' outputs; EVAL_MODELS='models.own=...' picks others)
EVAL_MODELS ?=
evaluate: $(STAMP)
	$(PY) evaluate.py $(EVAL_MODELS) stages=[table3]

# the same on 30 configurations per cloth (test_seed's list extended: its first 6 are evaluate's;
# generated once, about 26 min on 2 workers), for intervals over configurations that say something
evaluate-30: $(STAMP)
	$(PY) evaluate.py $(EVAL_MODELS) stages=[table3] data.configurations=30 "test_dir='data/test30_{cloth}_s1000'" out=outputs/evaluate_30

# The closed-loop protocol (issue 4): seed 003's 20 attempts per cloth with the own model and with
# the oracle, then 100 more per unseen cloth for tighter intervals; reproduce-fused adds the
# paper's fused (local + global) detector in the loop on the same 20 seeds (same cache, resumes).
# Needs the trained models (make table3), or REPRO_MODELS=release: the committed models/ (checked
# against models/MANIFEST.json; no training), into outputs/reproduce/release/.
REPRO = outputs/reproduce
REPRO_MODELS ?= runs
ifeq ($(REPRO_MODELS),release)
REPRO_ARGS = models=release
REPRO_OUT = $(REPRO)/release
REPRO_CHECK = $(PY) scripts/release_models.py --check
else ifeq ($(REPRO_MODELS),runs)
REPRO_ARGS = $(EVAL_MODELS)
REPRO_OUT = $(REPRO)
REPRO_CHECK = for f in outputs/runs/local_patch_scale/model.onnx outputs/runs/global_fcn/model.onnx outputs/runs/edge_unet_pair/model.onnx outputs/runs/corner_state/model.onnx outputs/runs/corner_locator/model.onnx; do \
	  test -f $$f || { echo "missing $$f: train the models first (make -j2 models TRAIN_MINUTES=45 TRAIN_THREADS=1, about 3 hours on 2 cores), or make reproduce REPRO_MODELS=release"; exit 1; }; done
else
REPRO_CHECK = echo "REPRO_MODELS must be runs (outputs/runs/, make models) or release (models/), got $(REPRO_MODELS)"; exit 2
endif
reproduce: $(STAMP)
	@$(REPRO_CHECK)
	time $(PY) evaluate.py $(REPRO_ARGS) stages=[episodes] episodes.attempts=20 'episodes.methods=[own,oracle]' out=$(REPRO_OUT)/p20
	time $(PY) evaluate.py $(REPRO_ARGS) stages=[episodes] episodes.attempts=100 \
	  episodes.first_seed=200000 'episodes.methods=[own,oracle]' 'episodes.cloths=[a,b,c,d]' out=$(REPRO_OUT)/p100

reproduce-fused: $(STAMP)
	time $(PY) evaluate.py $(EVAL_MODELS) stages=[episodes] episodes.attempts=20 'episodes.methods=[own,oracle,fused]' out=$(REPRO)/p20

bench-perception: $(STAMP)
	$(PY) benchmarks/perception.py

# the controller's decision per frame, split by stage (edges, corner analysis, windows, corner nets)
bench-controller: $(STAMP)
	$(PY) benchmarks/controller.py --threads 2

# Random / Hough forests (issue 5): training time per tree against scikit-learn, inference time
# per frame, peak RAM; writes docs/bench_forests.txt (BENCH_FORESTS=--quick for a short run).
BENCH_FORESTS ?=
bench-forests: $(STAMP)
	$(PY) benchmarks/forests.py $(BENCH_FORESTS)

# Seed 000's forests on the training towel (data/paper_train_s0, generated on first use), paper
# settings (60 trees, 5000 tests x 70 thresholds); about 10 and 15 min on 2 cores.
FOREST_THREADS ?= 2
train-forest-edges: $(STAMP)
	$(PY) train.py model=forest_edges threads=$(FOREST_THREADS) hydra.run.dir=outputs/runs/forest_edges

# The corner-state classifier trains on data/paper_train_s0 plus STATE_EXTRA: 80 more training-towel
# configurations of 8 views (seed 1; generated on first use, about 26 min on 2 workers; a complete set
# is left as it is), which only
# train: the validation split stays paper_train_s0's (datamodule.extra_split=false).
STATE_EXTRA = data/states_train_s1
STATE_EXTRA_GEN = data=paper data.configurations=80 data.views=8 seed=1
STATE_TRAIN = $(PY) train.py model=corner_state threads=$(TRAIN_THREADS) callbacks.progress.refresh_rate=20 \
	  'datamodule.extra_dirs=[$(STATE_EXTRA)]' datamodule.extra_split=false
state-data: $(STAMP) paper-data
	$(PY) -m clothsim.generate $(STATE_EXTRA_GEN) workers=2 out=$(STATE_EXTRA)

train-corner-state: state-data
	$(STATE_TRAIN) hydra.run.dir=outputs/runs/corner_state

# An ensemble of corner-state models (this project's addition): the members are the recipe above
# with other seeds (init, batch order and which 8 of paper_train_s0's configurations validate),
# and the exported model averages their probabilities with the seed-0 model's
# (outputs/runs/corner_state_ens/model.onnx; evaluate with models.corner_state=<it>).
# make -j2 train-corner-state-ensemble TRAIN_THREADS=1 trains two members at a time.
STATE_SEEDS ?= 1 2
STATE_MEMBERS = $(foreach s,$(STATE_SEEDS),outputs/runs/corner_state_seed$(s)/model.onnx)
outputs/runs/corner_state_seed%/model.onnx: | state-data
	$(STATE_TRAIN) seed=$* hydra.run.dir=outputs/runs/corner_state_seed$*

train-corner-state-ensemble: $(STATE_MEMBERS)
	@test -f outputs/runs/corner_state/model.onnx || $(MAKE) train-corner-state
	$(PY) scripts/export_state_ensemble.py outputs/runs/corner_state/checkpoints/best-*.ckpt \
	  $(foreach s,$(STATE_SEEDS),outputs/runs/corner_state_seed$(s)/checkpoints/best-*.ckpt) --out outputs/runs/corner_state_ens/model.onnx

# the corner locator (policy.locator): the same windows as corner_state, about 25 min on 2 cores
train-corner-locator: $(STAMP) paper-data
	$(PY) train.py model=corner_locator threads=$(TRAIN_THREADS) hydra.run.dir=outputs/runs/corner_locator callbacks.progress.refresh_rate=20

# where the planner aims for real / visible corners, on the training towel's validation
# configurations: following the hem (corners.locate) against the corner locator
grasp-aim: $(STAMP)
	$(PY) scripts/grasp_aim.py data/paper_train_s0 --val-only
	$(PY) scripts/grasp_aim.py data/paper_train_s0 --val-only --locator outputs/runs/corner_locator/model.onnx

# The corner-state classifier on data/heldout_train_s2 (24 training-towel configurations x 12 views,
# never trained on; generated on first use, about 8 min on 2 workers): the release against the recipe's
# model (make train-corner-state), with the paired interval over resampled configurations.
HELDOUT = data/heldout_train_s2
state-heldout: $(STAMP)
	$(PY) -m clothsim.generate data=paper data.configurations=24 data.views=12 seed=2 workers=2 out=$(HELDOUT)
	$(PY) scripts/lateral_accuracy.py $(HELDOUT) --own models/own.onnx --state-model models/corner_state.onnx \
	  --state-model outputs/runs/corner_state/model.onnx

# The corner-state classifier on each unseen cloth's first looks, offline: 40 configurations x 2 views of
# a-d (LOOK_SEED, disjoint from every training, test and episode seed; generated on first use, about
# 2.5 (b) to 16 (c) min a cloth on 2 workers). A view is an initial hang as an attempt's first frame is, so
# this stands in for the closed loop's first classified step in minutes instead of an hour (docs/state_tta.txt).
# STATE_UNSEEN_ARGS: more lateral_accuracy.py options, e.g. --state-model <other>.onnx or --tta-relief 1.0 --tta-shift 2.
LOOK_SEED = 7000
LOOK_SETS = $(foreach c,a b c d,data/look_$(c)_s$(LOOK_SEED))
STATE_UNSEEN_ARGS ?=
state-unseen: $(STAMP)
	for c in a b c d; do $(PY) -m clothsim.generate data=test cloth=$$c data.configurations=40 data.views=2 \
	  seed=$(LOOK_SEED) workers=2 out=data/look_$${c}_s$(LOOK_SEED) || exit 1; done
	$(PY) scripts/lateral_accuracy.py $(LOOK_SETS) --own models/own.onnx --state-model models/corner_state.onnx \
	  $(STATE_UNSEEN_ARGS)

lateral-accuracy: $(STAMP)
	$(PY) scripts/lateral_accuracy.py data/test_a_s1000 data/test_b_s1000 data/test_c_s1000 data/test_d_s1000 \
	  --state-model outputs/runs/corner_state/model.onnx

train-hough-corner: $(STAMP)
	$(PY) train.py model=hough_corner threads=$(FOREST_THREADS) hydra.run.dir=outputs/runs/hough_corner

plots: $(STAMP)
	$(PY) scripts/plot_training.py $(wildcard outputs/runs/local_patch outputs/runs/local_patch_ft outputs/runs/global_fcn outputs/runs/edge_unet outputs/runs/edge_unet_ft outputs/runs/local_patch_scale outputs/runs/edge_unet_scale) --out docs/training_curves.png

dataset-size: $(STAMP)
	$(PY) scripts/dataset_size.py --model local_patch --sizes 1 2 4 8 16 32 --minutes 4

# training first, then scoring (as prerequisites, `make -j2` would start evaluate beside the training)
table3: $(STAMP)
	$(MAKE) train-scale
	$(MAKE) evaluate plots

# Every model that `make reproduce` reads, with the recipes of "The models" in docs/measured.md (the three edge
# models, the corner-state classifier and the corner locator): `make -j2 models TRAIN_MINUTES=45
# TRAIN_THREADS=1` runs two at a time, about 3 h on 2 cores.
models: train-scale train-corner-state train-corner-locator

clean-data:
	rm -rf data/demo_train data/demo_test_* outputs/demo
