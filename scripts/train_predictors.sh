#!/usr/bin/env bash
# Train the shipped predictor weights: the vanilla LSTM and SR-LSTM on every leave-one-out split.
# Each run checkpoints every epoch and resumes when started again; weights and their JSON records
# go to ecas_mj/prediction/weights/. Logs go to runs/train/. One torch thread each (2-core machine).
# The recipe is TrainConfig's defaults (ecas_mj/prediction/train.py: 8 epochs, seed 0, training
# windows at three time scales, val at the test scene's time step); each JSON records it in full.
# A checkpoint (*.ckpt) left by another recipe stops the run: delete it to retrain.
#   ECAS_MJ_DATA=../shared/datasets/eth_ucy bash scripts/train_predictors.sh [split ...]
set -euo pipefail
splits=("$@")
[ ${#splits[@]} -gt 0 ] || splits=(eth hotel univ zara1 zara2)
mkdir -p runs/train
for model in lstm sr-lstm; do
  for split in "${splits[@]}"; do
    echo "== $model $split"
    ecas-mj predict train --model "$model" --split "$split" --threads 1 2>&1 | tee "runs/train/${model}_${split}.log" | grep -v "━"
  done
done
