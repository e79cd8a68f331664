"""Studies over many runs: parameter sweeps (``sweep``), the laws side by side (``compare``), the
paper's figures (``reproduce``) and the speed benchmark (``bench``); sweep and reproduce run their
jobs through one ``executor``.
"""
