#!/usr/bin/env bash
# The GPU check, prepared to run in at most ~10 minutes on a CUDA machine (not run by CI: it needs a GPU):
#   1. make setup-gpu (torch's CUDA build and spconv-cu126 in place of the CPU wheels);
#   2. python -m bench perception (its CPU rows and, with CUDA, the same rows on the GPU: s/view, peak memory);
#   3. the quick data half (a few minutes on 16 cores), then 300 steps of the paper profile's training on it
#      (python -m bench.gpu_training: s/view with the point heads and with every head, peak CUDA memory).
# Everything it prints is also written to artifacts/bench/gpu-check.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p artifacts/bench
out=artifacts/bench/gpu-check.txt
: > "$out"
make setup-gpu 2>&1 | tail -n 3 | tee -a "$out"
.venv/bin/python -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'"
timeout 240 .venv/bin/python -m bench perception 2>&1 | tee -a "$out"
root=artifacts/gpu-check-stores
DISCO_DASK_WORKERS="$(nproc)" timeout 300 .venv/bin/luigi --module tasks Annotate --profile quick \
  --store-root "$root" --workers 1 > artifacts/bench/gpu-check-data.log 2>&1
timeout 240 .venv/bin/python -m bench.gpu_training --root "$root" --steps "${STEPS:-300}" 2>&1 | tee -a "$out"
