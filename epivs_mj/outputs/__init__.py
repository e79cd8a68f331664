"""What a run leaves: log files (``record``), plots from them (``plots``, its ``plot_*`` panels over
``run_log``; ``plot_worker``) and videos (``video``, its ``*_panel``, ``top_view``, ``status_strip``
and ``frame_*`` modules). They read recordings, never the live simulation.
"""
