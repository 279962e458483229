"""Sub-commands of the ``layeranim`` command line (one module each)."""
