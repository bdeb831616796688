# Stage 1 of models/pvtol_nnrccm_p_position.safetensors, z = positions alone (the paper's NN-RCCM-P)
# (TrainConfig fields; the rest default), the recipe of pvtol_nnrccm_p_stage1.yaml: start from
# the NN-CCM model, whose metric already contracts robustly, and shape it with the tube objective
# at a low learning rate and tube weight (Adam normalises the step, so the tube term moves the
# networks at full speed whenever the hinges are quiet: a small weight and rate keep the
# violation rate down). Half the training pairs are drawn state-anchored, for the boundary of X.
outputs: [position]
epochs: 20
init_from: models/pvtol_nnccm.safetensors
tube_warmup_epochs: 3
lr_schedule: cosine
lr: 0.0003
tube_weight: 0.02
state_anchored_fraction: 0.5
