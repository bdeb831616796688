"""The RCCM-P baseline: its problem data, the SDP search, the cutting-plane scheme, the polynomial
metric and the geodesic controller."""
