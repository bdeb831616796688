# Training settings of models/pvtol_nnrccm_p.safetensors (TrainConfig fields; the rest default).
outputs: [position, input]
epochs: 30
tube_warmup_epochs: 9
