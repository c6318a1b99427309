"""Seed 002: stripmap UAV-SAR trajectory and resource optimisation (model, SCA with CasADi, N search, benchmarks)."""
