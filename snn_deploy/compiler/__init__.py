"""The compiler: a float SpikeCloudNet checkpoint -> a split Loihi 2 + host deployment.

``checkpoint -> ir.Graph -> fuse_bn -> map_neurons -> quantise -> finetune -> partition -> emit``.
Each pass is a pure function from one ``ir.Graph`` to the next (``passes/``); ``partition`` is a
pure function from layer geometries and a target to a ``CoreMap``; ``emit/`` writes the DEPLOY
directory (netx HDF5, ONNX, NIR, manifest, report); ``pipeline`` strings them together. Decisions
(rounding, ``>`` vs ``>=``, scales, message bits, the core model) are in ``docs/compiler.md``.
"""
