"""Tests of cell.bench: the paper's single experiments, the calibration against the paper."""
