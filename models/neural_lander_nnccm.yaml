# Settings of models/neural_lander_nnccm.safetensors (TrainConfig fields; the rest default): the NN-CCM
# baseline, also the starting point of models/neural_lander_nnrccm.safetensors.
system: neural_lander
method: nnccm
samples: 65536
epochs: 8
