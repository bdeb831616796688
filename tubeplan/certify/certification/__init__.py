"""Certification: the conditions C1..C4, exact tubes, the verifier, the falsifier, the continuum
and interval certificates, and the check of a model's claims."""
