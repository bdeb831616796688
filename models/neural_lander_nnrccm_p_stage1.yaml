# Stage 1 of models/neural_lander_nnrccm_p.safetensors, written to runs/neural_lander_nnrccm_p_stage1.safetensors (TrainConfig fields; the rest default):
# NN-RCCM-P (z = positions, as in the paper), fine-tuned from the NN-CCM model (train that first)
# at a low rate and tube weight, with mu trained.
system: neural_lander
outputs: [position]
samples: 65536
epochs: 10
tube_warmup_epochs: 3
tube_weight: 0.02
lr: 0.0003
init_from: models/neural_lander_nnccm.safetensors
train_mu: true
lr_schedule: cosine
