"""Diagnostics of trained models on their own data (`imlectl diagnose`)."""
