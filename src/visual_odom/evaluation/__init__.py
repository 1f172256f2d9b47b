"""Scoring a solution: run it in lockstep, compare with the ground truth, report."""
