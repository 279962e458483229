"""Benchmarks, one module per topic, each with a ``main()`` printing a Markdown table."""
