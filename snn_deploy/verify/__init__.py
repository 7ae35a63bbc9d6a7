"""Verification of a deployment: Lava's CPU simulation against the bit-exact emulator.

- Lava's side comes from :mod:`snn_deploy.lava` (``run_netx``).
- :mod:`.compare`: layer-by-layer, step-by-step mismatch counts and the first divergence.
- :mod:`.deployment`: ``verify_deployment`` (what ``snn-deploy verify`` runs).
"""
