#!/usr/bin/env bash
# The GPU check (issue 25): the training-speed bench on the device, then a short paper-preset
# Sawyer-Peg pixel run; about 10 minutes in all. Usage: bash scripts/gpu_check.sh [OUT_DIR]
# (default runs/gpu_check). Needs the set-up of scripts/setup.sh and a CUDA build of torch.
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-.venv/bin/python}
out=${1:-runs/gpu_check}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
"$python" -c "import torch; assert torch.cuda.is_available(), 'torch sees no CUDA device'"
timeout 420 "$python" -m pixel_fans.bench.train_speed --preset paper | tee "$out/train_speed.txt"
timeout 240 "$python" -m pixel_fans.train --task sawyer_peg --pixels --preset paper \
    --device cuda --init-episodes 5 --init-updates 100 --total-steps 1000 --eval-every 0 \
    --no-rerun --run-dir "$out/sawyer_peg_paper" 2>&1 | tail -n 3 | tee "$out/sawyer_peg.txt"
echo "figures in $out"
