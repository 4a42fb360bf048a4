"""Input and output: atomic writes, provenance, video frames and rheometer exports."""
