"""The pipeline steps, one module per command: each reads its inputs, runs the wings and writes its outputs."""
