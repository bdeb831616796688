# session 18: the certificates of rate_c's controller (rate_b's, trained on the wide box): its own
# metric and metrics of their own for position, input and phidot, each verified on 10^6 samples and
# a 40,000-start falsifier, combined
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/combined_rc.yaml --resume
system: pvtol
model: runs/several/combined_rc_full.safetensors
description: 'several certificates (docs/verification.md, session 18): rate_c with metrics of its own for
  position, input and phidot and its shared metric, on phidot +-1.8'
certificates:  # the first is the primary: the metric trained with the controller
  shared: experiments/several_certificates/rate_c.yaml
  position: experiments/several_certificates/own_position_rc.yaml
  input: experiments/several_certificates/own_input_rc.yaml
  phidot: experiments/several_certificates/own_phidot_rc.yaml
verify: {samples: 1000000, falsifier_starts: 40000, falsifier_iters: 50}
