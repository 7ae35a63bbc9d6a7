"""snn-deploy: compile, emulate and deploy SpikeCloudNet on Loihi 2 (and a host CPU/GPU).

Heavy libraries (torch, lava) are imported by the modules that need them, never here, so that
``snn-deploy --help`` stays fast.
"""

__version__ = "0.1.0"
