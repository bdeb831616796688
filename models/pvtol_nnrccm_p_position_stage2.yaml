# Stage 2 of models/pvtol_nnrccm_p_position.safetensors, z = positions alone (TrainConfig fields;
# the rest default), written to runs/pvtol_nnrccm_p_position_stage2.safetensors: continue from stage 1 (models/pvtol_nnrccm_p_position_stage1.yaml, written to runs/) at a third of its rate.
outputs: [position]
epochs: 20
init_from: runs/pvtol_nnrccm_p_position_stage1.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.0001
tube_weight: 0.02
state_anchored_fraction: 0.5
