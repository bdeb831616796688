# Stage 4 (last) of scripts/train_pvtol_from_scratch.sh: the tail objective (settings of models/pvtol_nnrccm_p.yaml).
outputs: [position, input]
objective: tail
epochs: 10
init_from: runs/pvtol_quick/stage2.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.05
tube_weight: 0.3
tail_fraction: 0.02
state_anchored_fraction: 0.5
