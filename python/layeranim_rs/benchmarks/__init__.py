"""Benchmarks: one module per topic with a ``main()`` printing a Markdown table."""
