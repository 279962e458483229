"""Benchmarks run by ``python -m layeranim_rs.bench``: one module per topic, each with
a ``main()`` that prints a Markdown table."""
