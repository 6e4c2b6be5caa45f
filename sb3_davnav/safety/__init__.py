"""The trust boundary: reading files that could run code (pickles) without running it
(`unpickler`).
"""
