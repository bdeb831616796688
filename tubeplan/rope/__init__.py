"""The rope's data pipeline (issue 15): expert demonstrations on the true rope
(:mod:`tubeplan.rope.demonstrations`), the learned control-affine model fitted to them and its
model-error bound (:mod:`tubeplan.rope.dynamics_fit`). Pure functions returning data; the files
are written by the ``tubeplan rope`` commands."""
