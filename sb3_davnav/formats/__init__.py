"""File formats: rl-zoo YAML hyperparameters and run folders (`zoo`), model zips that carry
their env (`model_files`).
"""
