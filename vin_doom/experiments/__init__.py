"""The paper's experiments (from scratch, transfer) and their results: curves, tables,
summaries.
"""
