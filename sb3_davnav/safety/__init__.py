"""The trust boundary: reading what others wrote without running it: pickles (`unpickler`), rl-zoo's
Python-literal strings (`literals`), the classes a config or file may name (`classes`), model zips (`model_zip`).
"""
