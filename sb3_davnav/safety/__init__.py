"""The trust boundary, reading what others wrote without running it: pickles (`unpickler`),
rl-zoo's literal strings (`literals`), the class allow-lists (`classes`), model zips (`model_zip`).
"""
