"""What a run leaves: log files (``record``), plots from them (``plots``, ``plot_worker``) and
videos (``video``). They read recordings, never the live simulation.
"""
