# Training settings of models/pvtol_nnrccm_p.safetensors (TrainConfig fields; the rest default).
# It starts from the NN-CCM model, whose metric already contracts robustly, and shapes it with
# the tube objective; train that one first (see models/README.md).
outputs: [position, input]
epochs: 15
init_from: models/pvtol_nnccm.safetensors
tube_warmup_epochs: 3
