"""Evaluation: recogniser-based scores of generated motions, motion-prediction benchmarks."""
