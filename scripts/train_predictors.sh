#!/usr/bin/env bash
# Train the shipped predictor weights: the vanilla LSTM and SR-LSTM on every leave-one-out split.
# Each run checkpoints every epoch and resumes when started again; weights and their JSON records
# go to ecas_mj/prediction/weights/. Logs go to runs/train/. One torch thread each (2-core machine).
#
# Two recipes (ecas_mj/prediction/train.py, 8 epochs, seed 0 both); which one each split ships was
# chosen per split on val files only (benchmarks/prediction_select.py; rule and val numbers in each
# JSON's "selection" field and in BENCHMARKS.md's Prediction section):
#   new (ETH split, both models): TrainConfig's defaults -- training windows at three time scales,
#       every 4th window, checkpoint picked on the val files at the test scene's time step. The
#       shipped files are the ones made by this script at 7b9fc7f.
#   old (HOTEL, UNIV, ZARA1, ZARA2, both models): one time scale, every 2nd window, checkpoint
#       picked on the val files at their own time steps (OLD in benchmarks/prediction_val.py). The
#       shipped files were made by this script with the training code of 1a27339 (then
#       TrainConfig's defaults), committed in 30dbd7b; the exact files are
#       `git show 634bd49:ecas_mj/prediction/weights/MODEL_SPLIT.{pt,json}`. Retraining them here
#       runs today's code with those settings (the LSTM's val scores matched the first weights to
#       three decimals on the ETH split, BENCHMARKS.md; bit-equality is not checked).
# A checkpoint (*.ckpt) left by another recipe stops the run: delete it to retrain.
#   ECAS_MJ_DATA=../shared/datasets/eth_ucy bash scripts/train_predictors.sh [split ...]
set -euo pipefail
splits=("$@")
[ ${#splits[@]} -gt 0 ] || splits=(eth hotel univ zara1 zara2)
mkdir -p runs/train
for model in lstm sr-lstm; do
  for split in "${splits[@]}"; do
    log="runs/train/${model}_${split}.log"
    if [ "$split" = eth ]; then
      echo "== $model $split (new recipe)"
      ecas-mj predict train --model "$model" --split "$split" --threads 1 2>&1 | tee "$log" | grep -v "━"
    else
      echo "== $model $split (old recipe)"
      python - "$model" "$split" <<'PY' 2>&1 | tee "$log" | grep -v "━"
import sys
import torch
from ecas_mj.prediction.train import TrainConfig, train
torch.set_num_threads(1)
cfg = TrainConfig(model=sys.argv[1], split=sys.argv[2], time_stretch=(1.0,), window_stride=2, val_at_test_dt=False)
r = train(cfg)
print(f"{cfg.model} {cfg.split}: chosen epoch {r['chosen_epoch']}, val ADE/FDE {r['val']['ade']:.3f}/{r['val']['fde']:.3f} m")
PY
    fi
  done
done
