"""Speed benchmarks of the project (`make bench`, `gprtwin bench`, `python -m scenarios.benchmarks`).

Every entry times the production functions with the production defaults: flight (fly_survey), forward
(synthesize), chain (run_chain's interpolation, PSM and co-registration stages; LiveImager.add_sweep),
masked_sar (masked_sar_image), scenario (run_scenario, process_scenario_dataset); ied_data holds the synthetic
seed 000 IED acquisition the chain benchmarks run on; run (also __main__) runs each in its own process.
"""
