"""The application layer, just under the CLI: work that runs several stages together.

- :mod:`.energy`: the energy / latency report of a deployment or of any netx file (runs the
  emulator for real activity, times the dense full-scan reference, adds the classical baseline,
  prices everything with the cost model).
- :mod:`.demo`: ``snn-deploy demo`` (simulate, compile, verify, run, energy).
"""
