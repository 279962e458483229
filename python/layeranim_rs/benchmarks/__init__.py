"""Benchmarks: each module has a ``main()`` that prints a Markdown table."""
