# Counterexample-guided fine-tuning, stage 2 (issue 12 groundwork): from stage 1, a stronger
# falsifier every epoch (1,024 starts x 25 steps), a heavier Q hinge with a larger margin.
#   tubeplan train pvtol --config scripts/experiments/pvtol_cegis_stage2.yaml --out runs/cegis/pvtol_cegis2.safetensors
outputs: [position, input]
objective: tail
epochs: 30
init_from: runs/cegis/pvtol_cegis.safetensors
tube_warmup_epochs: 0
lr_schedule: cosine
lr: 0.00003
lr_final: 0.000003
lam: 0.5
lam_margin: 0.05
margin: 0.03
tube_weight: 0.3
tail_fraction: 0.02
state_anchored_fraction: 0.3
boundary_fraction: 0.5
falsifier_starts: 1024
falsifier_iters: 25
replay_size: 30000
q_weight: 100.0
