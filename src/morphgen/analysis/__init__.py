"""Analysis: statistics, figures and reports read from experiment and run directories only.

Nothing here imports the training loop (or torch): a report can be made on a machine that never trained.
"""
