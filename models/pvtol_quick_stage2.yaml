# Stage 3 of scripts/train_pvtol_from_scratch.sh: the tail objective (settings of models/pvtol_nnrccm_p_stage3.yaml).
outputs: [position, input]
objective: tail
epochs: 10
init_from: runs/pvtol_quick/stage1.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.05
tube_weight: 0.2
tail_fraction: 0.02
