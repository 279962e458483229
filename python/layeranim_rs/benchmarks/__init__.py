"""Benchmarks: each module has a ``main()`` printing a Markdown table."""
