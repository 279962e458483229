"""The scan-to-rig and animation pipeline: library models, fitting, the layered
model bundle, and the build / animate / demo steps."""
