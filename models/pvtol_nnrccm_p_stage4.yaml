# Stage 4 of models/pvtol_nnrccm_p.safetensors, written to runs/pvtol_nnrccm_p_stage4.safetensors:
# stage 3 once more, from its networks (the cosine schedule restarts).
outputs: [position, input]
objective: tail
epochs: 10
init_from: runs/pvtol_nnrccm_p_stage3.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
lam: 0.5
lam_margin: 0.05
tube_weight: 0.2
tail_fraction: 0.02
