"""The operator's web HMI: a zenoh client of one cell or a line of cells, served with FastAPI (docs/hmi.md)."""
