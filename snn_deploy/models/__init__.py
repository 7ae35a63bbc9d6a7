"""SpikeCloudNet in PyTorch: PLIF neuron, SCNet backbone, host network (bridge, neck, center head),
decoding, the dense full-scan reference and checkpoints.

Modules: ``plif``, ``backbone``, ``host``, ``decode``, ``spikecloudnet``, ``dense_reference``,
``config`` (the recipe's model section), ``checkpoint``. Import them directly; this package file
stays empty so that importing a submodule costs only what it needs.
"""
