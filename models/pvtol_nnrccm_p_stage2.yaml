# Stage 2 of models/pvtol_nnrccm_p.safetensors (TrainConfig fields; the rest default), written to
# runs/pvtol_nnrccm_p_stage2.safetensors: continue from stage 1 (models/pvtol_nnrccm_p_stage1.yaml,
# written to runs/) at a third of its rate.
outputs: [position, input]
epochs: 20
init_from: runs/pvtol_nnrccm_p_stage1.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
tube_weight: 0.02
state_anchored_fraction: 0.5
