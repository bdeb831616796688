# session 17's best: the four certificates of rate_b's controller on the wide box, each verified on
# 10^6 samples and a 40,000-start falsifier, combined (docs/verification.md, session 17)
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/combined_rb3.yaml --resume
system: pvtol
model: runs/several/combined_rb3_full.safetensors
description: 'several certificates (docs/verification.md, "A stiffer controller, and a box widened in phidot"):
  rate_b with metrics of its own for position, input and phidot and its shared metric, on phidot +-1.8'
certificates:  # in the order session 17 combined them by hand (position the primary)
  position: experiments/several_certificates/own_position_rb.yaml
  input: experiments/several_certificates/own_input_rb3.yaml
  phidot: experiments/several_certificates/own_phidot_rb3.yaml
  shared: experiments/several_certificates/rate_b_wide.yaml
verify: {samples: 1000000, falsifier_starts: 40000, falsifier_iters: 50}
