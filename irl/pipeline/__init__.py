"""The pipeline: the run folder, content-based freshness and one module per stage.

Each stage module (``expert``, ``demos``, ``features``, ``learn``, ``evaluate``) reads the previous
stages' files and writes its own; the simulator layer (``experts``) is wired in here and only here.
"""
