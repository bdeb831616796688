# Settings of models/two_link_arm_nnccm.safetensors (TrainConfig fields; the rest default): the
# NN-CCM baseline (C4 is a soft penalty here: B(x) is the inverse inertia), also the starting
# point of models/two_link_arm_nnrccm_p.safetensors.
system: two_link_arm
method: nnccm
samples: 131072
epochs: 12
lr_schedule: cosine
