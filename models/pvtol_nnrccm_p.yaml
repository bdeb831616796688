# Stage 5 (last) of models/pvtol_nnrccm_p.safetensors: the tail objective from stage 4, with
# half the training pairs state-anchored (x uniform in X, x* around it) and tube weight 0.3.
outputs: [position, input]
objective: tail
epochs: 10
init_from: runs/pvtol_nnrccm_p_stage4.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.05
tube_weight: 0.3
tail_fraction: 0.02
state_anchored_fraction: 0.5
