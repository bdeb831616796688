# Stage 3 of models/pvtol_nnrccm_p_position.safetensors (z = positions), written to
# runs/pvtol_nnrccm_p_position_stage3.safetensors: the tail objective from stage 2.
outputs: [position]
objective: tail
epochs: 10
init_from: runs/pvtol_nnrccm_p_position_stage2.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.1
tube_weight: 0.2
tail_fraction: 0.02
