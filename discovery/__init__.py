"""Discrepancy discovery: locate a mismatch between a model and recordings, name the missing
physics from a typed hypothesis library, insert it by graph editing, refit, show the fit improve."""
