"""GPR forward model: synthesises the A-scans a UAV-mounted radar records over a buried scene.

Entry point: `gprsar.forward.synthesize.synthesize(scene, radar, geometry, tx_pos_enu, rx_pos_enu, channel, ...)`.
Modules: refraction (Snell ray solver), layered_media (Fresnel, losses, interface echoes), waveforms,
antenna (beam pattern), targets, clutter, rough_surface, kernels (numba), __main__ (CLI); its speed
benchmark is scenarios.benchmarks.forward.
"""
