# Stage 4 (last) of models/pvtol_nnrccm_p_position.safetensors (z = positions): stage 3 once more,
# from its networks.
outputs: [position]
objective: tail
epochs: 10
init_from: runs/pvtol_nnrccm_p_position_stage3.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.1
tube_weight: 0.2
tail_fraction: 0.02
