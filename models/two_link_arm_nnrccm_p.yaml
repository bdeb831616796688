# Settings of models/two_link_arm_nnrccm_p.safetensors (TrainConfig fields; the rest default):
# NN-RCCM-P (z = positions, the joint angles), fine-tuned from the NN-CCM model (train that
# first) at a low rate and tube weight, with mu trained.
system: two_link_arm
outputs: [position]
samples: 65536
epochs: 10
tube_warmup_epochs: 3
tube_weight: 0.02
lr: 0.0003
init_from: models/two_link_arm_nnccm.safetensors
train_mu: true
lr_schedule: cosine
