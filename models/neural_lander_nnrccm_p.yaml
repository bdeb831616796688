# Stage 2 (last) of models/neural_lander_nnrccm_p.safetensors: the tail objective (the certified tube
# itself: mu_i and b_i averaged over the top 2% of each batch) from stage 1.
system: neural_lander
outputs: [position]
samples: 65536
objective: tail
epochs: 8
init_from: runs/neural_lander_nnrccm_p_stage1.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam_margin: 0.1
tube_weight: 0.2
tail_fraction: 0.02
