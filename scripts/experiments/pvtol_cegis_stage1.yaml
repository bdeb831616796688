# Counterexample-guided fine-tuning of the shipped PVTOL NN-RCCM-P model, stage 1 (issue 12
# groundwork): the falsifier's end points (256 starts x 15 steps per epoch) replayed, half of the
# fixed set face-heavy, the tail objective with its Q hinge weighted 30.
#   tubeplan train pvtol --config scripts/experiments/pvtol_cegis_stage1.yaml --out runs/cegis/pvtol_cegis.safetensors
outputs: [position, input]
objective: tail
epochs: 20
init_from: models/pvtol_nnrccm_p.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.00003
lr_final: 0.000003
lam: 0.5
lam_margin: 0.05
margin: 0.02
tube_weight: 0.3
tail_fraction: 0.02
state_anchored_fraction: 0.3
boundary_fraction: 0.5
falsifier_starts: 256
falsifier_iters: 15
replay_size: 20000
q_weight: 30.0
