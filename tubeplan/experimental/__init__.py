"""Methods that ship no model, kept runnable and tested: each plugs into the method table
(:mod:`tubeplan.certify.methods`) by name, so nothing below this package imports it."""
