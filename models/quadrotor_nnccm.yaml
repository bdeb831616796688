# Settings of models/quadrotor_nnccm.safetensors (TrainConfig fields; the rest default): the NN-CCM
# baseline, also the starting point of models/quadrotor_nnrccm.safetensors.
system: quadrotor
method: nnccm
samples: 65536
epochs: 8
