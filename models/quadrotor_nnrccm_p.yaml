# Settings of models/quadrotor_nnrccm_p.safetensors (TrainConfig fields; the rest default):
# NN-RCCM-P (z = positions, as in the paper), fine-tuned from the NN-CCM model (train that first)
# at a low rate and tube weight, with mu trained; C1 and C3 at lambda itself (lam_margin 0), the
# rate the NN-CCM metric was trained for (C3 at 2 lambda = 1.2 fails at 96% of its samples).
system: quadrotor
outputs: [position]
samples: 65536
epochs: 8
tube_warmup_epochs: 2
tube_weight: 0.02
lr: 0.0003
lam_margin: 0.0
init_from: models/quadrotor_nnccm.safetensors
train_mu: true
lr_schedule: cosine
