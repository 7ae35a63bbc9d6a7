"""Verification of a deployment: Lava's CPU simulation against the bit-exact emulator.

- :mod:`.lava_run`: ``run_netx``, a netx file on ``Loihi2SimCfg(select_tag="fixed_pt")`` with every
  layer's ``s``, ``u``, ``v`` recorded; the runtime is always stopped.
- :mod:`.compare`: layer-by-layer, step-by-step mismatch counts and the first divergence.
- :mod:`.deployment`: ``verify_deployment`` (what ``snn-deploy verify`` runs).
"""
