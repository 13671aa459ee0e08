"""Shared matplotlib figures: dataset trajectories and RKHS vector fields (Agg backend, PNG)."""
