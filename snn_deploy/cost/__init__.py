"""Cost model: operation counts from real activity, per-target time and energy, Tables VI / VII.

Geometry comes from :mod:`snn_deploy.netx` (the one netx reader);
``coremap`` holds where every layer's neurons sit on the neuro cores; ``counts`` turns spikes
observed step by step into SynOps, neuron updates, messages and tile hops per layer and core;
``schedule`` is the scan's time line (scanline slots, the final update); ``estimate`` prices the
counts on a neuromorphic or a host (GPU/CPU) target; ``tables`` renders Table VI / VII.
"""
