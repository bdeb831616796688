# Counterexample-guided fine-tuning, stage 4 (issue 12 groundwork): from stage 3, the falsifier at
# 4,096 starts x 30 steps every epoch, the Q hinge weighted 1000 with a margin of 0.05.
#   tubeplan train pvtol --config scripts/experiments/pvtol_cegis_stage4.yaml --out runs/cegis/pvtol_cegis4.safetensors
outputs: [position, input]
objective: tail
epochs: 25
init_from: runs/cegis/pvtol_cegis3.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.00003
lr_final: 0.000003
lam: 0.5
lam_margin: 0.05
margin: 0.05
tube_weight: 0.3
tail_fraction: 0.02
state_anchored_fraction: 0.3
boundary_fraction: 0.5
falsifier_starts: 4096
falsifier_iters: 30
replay_size: 40000
q_weight: 1000.0
