"""The run: the loop that owns the clock (``loop``), its running figures (``stats``), and the
injected faults (``faults``).
"""
