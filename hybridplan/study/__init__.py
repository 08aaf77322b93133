"""Ablation studies: arms x runs of the pipeline, stored in SQLite, with their statistics."""
