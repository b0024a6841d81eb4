#!/bin/bash
# Issue #29 item 1 pilot: a CPU-size ACT on the cube (dim 64, 1 encoder/decoder/VAE-encoder layer, chunk 20,
# batch 64), seeds 1000 and 1001 in parallel, then 25 validation placements each. Resumable.
#   run.sh OUT STEPS [LR]      LR empty: LeRobot's own (1e-5)
# The pilot's three runs:
#   run.sh /work/runs/issue29/act 10000
#   run.sh /work/runs/issue29/act/lr1e-4 10000 1e-4
#   run.sh /work/runs/issue29/act/lr1e-4_20k 20000 1e-4
R=$1 STEPS=$2 LR=$3
mkdir -p $R
cd /work/main
export OMP_NUM_THREADS=1 MUJOCO_GL=egl
for s in 1000 1001; do
  [ -d $R/s$s/checkpoints/last/pretrained_model ] && continue
  ( /usr/bin/time -f "%e s" .venv/bin/lerobot-chopsticks train --config_path=configs/act.json --dataset.repo_id=local/chopsticks_cube \
    --dataset.root=/work/runs/issue29/data/cube --output_dir=$R/s$s --job_name=act_tiny_cube_s$s --steps=$STEPS --seed=$s \
    --num_workers=0 --save_checkpoint=true --policy.dim_model=64 --policy.n_heads=2 --policy.dim_feedforward=256 \
    --policy.n_encoder_layers=1 --policy.n_decoder_layers=1 --policy.n_vae_encoder_layers=1 --policy.chunk_size=20 \
    --policy.n_action_steps=20 --batch_size=64 ${LR:+--policy.optimizer_lr=$LR} --log_freq=1000 > $R/train_s$s.log 2>&1 ) &
done
wait
cd experiments
for s in 1000 1001; do
  [ -f $R/validation_s$s.json ] && continue
  ../.venv/bin/python -c "
import json
from pathlib import Path
from agent_seeds import validation_record
r = validation_record('cube', Path('$R/s$s/checkpoints/last/pretrained_model'), 25, 1500)
open('$R/validation_s$s.json', 'w').write(json.dumps(r, indent=1)); print(sum(r['successes']), '/ 25')
" > $R/validation_s$s.log 2>&1 &
done
wait
