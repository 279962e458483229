"""Benchmarks printing Markdown tables (``python -m layeranim_rs.benchmarks.<name>``)."""
