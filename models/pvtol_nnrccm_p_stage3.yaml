# Stage 3 of models/pvtol_nnrccm_p.safetensors, written to runs/pvtol_nnrccm_p_stage3.safetensors:
# the tail objective (the certified tube itself: mu_i and b_i averaged over the top 2% of each
# batch) from stage 2, whose networks already satisfy the conditions at 99.9% of samples.
outputs: [position, input]
objective: tail
epochs: 10
init_from: runs/pvtol_nnrccm_p_stage2.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.05
tube_weight: 0.2
tail_fraction: 0.02
