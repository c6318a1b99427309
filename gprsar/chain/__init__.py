"""The GPR-SAR processing chain (seed 000 Fig. 1, seed 001 Fig. 2): ScanRecords -> 3D images.

Stages, one module each: early_preprocessing (M-sequence correlation, time window, band limit), subsampling,
height_correction (radar height from the air-soil echo), height_shift (seed 000 eq. 1-2), average_subtraction,
svd_filter (distance-based SVD), interpolation (2D Delaunay, sparse barycentric weights), phase_shift_migration
(PSM, seed 000 eq. 4-7, bistatic offset correction), masked_sar (backprojection), coregistration (forward /
backward sweeps, equalization). pipeline.run_chain ties them together; live.LiveImager updates the image per
sweep. The application that processes a dataset file (image.h5, detections, metrics) is gprsar.process_dataset;
the chain imports neither detection nor metrics.
"""
