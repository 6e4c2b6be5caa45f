"""The embedded world: floor plans, scenes, depth and room acoustics. No RL in here."""
