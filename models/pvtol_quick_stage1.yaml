# Stage 2 of scripts/train_pvtol_from_scratch.sh (after a 6-epoch NN-CCM start, stage 1): the eigen
# objective, 12 epochs, as stage 1 of models/pvtol_nnrccm_p.yaml's chain but shorter.
outputs: [position, input]
epochs: 12
init_from: runs/pvtol_quick/nnccm.safetensors
tube_warmup_epochs: 2
lr_schedule: cosine
lr: 0.0003
tube_weight: 0.02
state_anchored_fraction: 0.5
