"""The pipeline: scan-to-rig and animate steps, and the layered model bundle."""
