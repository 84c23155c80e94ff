"""The pipeline: `harness reproduce`, sweeps over config cells, and the tables built from their summaries."""
